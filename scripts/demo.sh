#!/usr/bin/env bash
# The README's main job: set up (idempotent), start the SITL, fly a 10 m square in offboard through the bridge,
# land, print one JSON summary; exit status 0 only if the flight succeeded. Extra arguments go to the demo
# (e.g. --autopilot ardupilot, --attitude-hold 2, --tlog flight.tlog).
set -euo pipefail
top="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$top"
bash scripts/bootstrap.sh
export JSBSIM_DEBUG=0
exec .venv/bin/python -m companion demo "$@"
