#!/usr/bin/env bash
# The README's test command: sets up what is missing (scripts/setup.sh), then runs the whole
# pytest suite on loopback DDS. Extra arguments go to pytest (e.g. -k driver, -m "not slow").
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ROOT/scripts/setup.sh"
# shellcheck source=env.sh
source "$ROOT/scripts/env.sh"
cd "$ROOT"
exec "$SWINGBOARD_VENV/bin/python" -m pytest "$@"
