#!/usr/bin/env bash
# The README's main command: sets up what is missing, then runs a therapy session on the
# simulated bed (default: head profile, 2 cycles, the sim_can backend: the CiA 402 master and an
# emulated drive on a virtual CAN bus; --backend plant leaves CAN out) on simulated time in
# lockstep, paced to real time (the progress line shows the real-time factor achieved), recorded
# to runs/<session-id>/ with a report. Options go to swingboard-session:
#   --profile head|arm  --cycles N  --backend sim_can|plant|socketcan  --hardware
#   --realtime-factor F (0 = as fast as possible)  --start-at S (reproducible start)
#   --params-file YAML  --set NODE:NAME:=VALUE  --no-report          (see --help)
#   --panel [--panel-port P]  the therapist panel on http://127.0.0.1:8080/ (start the session there)
#   --live-view               the bed live in Foxglove (ws://127.0.0.1:8765)
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ROOT/scripts/setup.sh"
# shellcheck source=env.sh
source "$ROOT/scripts/env.sh"
cd "$ROOT"
exec "$SWINGBOARD_VENV/bin/swingboard-session" "$@"
