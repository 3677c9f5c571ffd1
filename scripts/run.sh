#!/usr/bin/env bash
# The README's main command: sets up what is missing, then runs a therapy session on the
# simulated bed (default: head profile, 2 cycles, the plant backend; --backend sim_can puts the
# CiA 402 master and an emulated drive on a virtual CAN bus in between), recorded to
# runs/<session-id>/ with a report. Options go to swingboard-session:
#   --profile head|arm  --cycles N  --backend sim_can|plant|socketcan  --hardware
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
