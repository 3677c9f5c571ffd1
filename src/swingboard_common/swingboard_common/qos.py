"""QoS profiles of the swingboard topics.

Control topics (setpoint, torque command, board state) are RELIABLE so the recorder can keep
every message, with a short KEEP_LAST queue so a slow subscriber never makes a publisher block
on stale data. The safety heartbeat is the same; receivers judge freshness by stamp and sequence.
"""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

CONTROL = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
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
