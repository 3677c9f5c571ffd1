"""QoS profiles of the swingboard topics.

Control topics (setpoint, torque command, board state) are RELIABLE so the recorder can keep
every message. Their KEEP_LAST history of 100 (0.1 s at 1 kHz) lets a reliable reader that was not
scheduled for a while still get what it missed (with 10 the recorder lost messages in 10 ms
stalls, measured by bench_recorder.py); a publisher never blocks on a slow subscriber. The safety heartbeat is the same; receivers judge freshness by stamp and sequence.
"""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

CONTROL = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                     reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# What a control loop subscribes with: only the newest message matters to it. After a stall it
# acts on the present state instead of working through a backlog of old ones (measured with a
# 100-deep queue: board state -> torque command p50 90 ms instead of 10 ms on a starved host).
CONTROL_LATEST = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                            reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
STATUS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# Latched-style status (last value delivered to late joiners), e.g. session status, load estimate.
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
# What the recorder subscribes with: deep enough to absorb a scheduling stall at 1 kHz.
RECORDER = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
