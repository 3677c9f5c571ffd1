# Foxglove WebSocket server (swingboard_view/foxglove_node.py; docs/live-view.md).
foxglove_bridge:
  ros__parameters:
    host: "127.0.0.1"      # loopback only; another address makes the bed's data readable from the network
    port: 8765             # ws://127.0.0.1:8765 in Foxglove's "Open connection"
    topics: ["/swingboard/*", "/tf", "/robot_description", "/diagnostics"]   # glob patterns
    max_rate: 50.0         # Hz per topic forwarded (0 = every message)
    discovery_period: 1.0  # s between looks for new topics
