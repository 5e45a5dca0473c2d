#!/usr/bin/env bash
# The README's main job: set up (idempotent), then the tower mission in configs/worlds/paper.yaml: the SITL and
# `python -m companion run` as two processes, the report scored against the world's truth; exit status 0 only on
# success. Extra arguments go to `python -m companion demo` (e.g. --autopilot ardupilot, --json, --record DIR).
set -euo pipefail
top="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$top"
bash scripts/bootstrap.sh
export JSBSIM_DEBUG=0
exec .venv/bin/python -m companion demo "$@"
