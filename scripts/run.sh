#!/usr/bin/env bash
# The README's main command: sets up what is missing, then runs a default head-exercise session
# on the simulated bed. (Bring-up of the full node graph lands with issue 9; until then this
# says what exists.)
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ROOT/scripts/setup.sh"
source "$ROOT/scripts/env.sh"
echo "swingboard: workspace ready in $SWINGBOARD_VENV (ROS_DOMAIN_ID=$ROS_DOMAIN_ID, loopback DDS)."
echo "swingboard: the session bring-up is not built yet; installed executables:"
ls "$SWINGBOARD_VENV/lib"/swingboard_*/ 2>/dev/null | sed 's/^/  /'
