# Session recorder (swingboard_recorder/recorder_node.py); every parameter is read-only (start-up).
# The bag goes to <output_directory>/<session_id>/<session_id>_<i>.mcap + metadata.yaml.
recorder:
  ros__parameters:
    topics: ["/swingboard/*", "/clock", "/tf", "/robot_description", "/diagnostics", "/parameter_events", "/rosout"]  # glob patterns; /clock: the simulated bed's clock (replay)
    output_directory: "runs"          # run.sh passes its run directory
    session_id: ""                    # "" = session-<UTC time>, e.g. session-20260101T120000Z
    compression: "zstd"               # zstd | lz4 | none (per MCAP chunk)
    chunk_size: 1048576               # bytes of messages per chunk
    chunk_interval: 0.04              # s; a chunk is closed at least this often: a SIGKILL loses at most this
                                      # plus reorder_window (0.05 s), i.e. < 0.1 s (swingboard-bag reindex mends the bag)
    max_file_size: 0                  # bytes; 0 = one file
    max_file_duration: 0.0            # s; 0 = one file
    min_free_space: 1073741824        # bytes; warn at start below this
    discovery_period: 0.5             # s between looks for new topics on the graph
    intake_period: 0.005              # s between batched takes of the queued messages
    parameter_nodes: ["trajectory_generator", "controller", "safety_monitor", "driver"]
