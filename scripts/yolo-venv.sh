#!/usr/bin/env bash
# A separate virtual environment with Ultralytics, only for the side-by-side timing in bench/detector_speed.py
# (YOLOv8n against our detector). Ultralytics is not a dependency of the project and is kept out of .venv: it
# pulls opencv-python (GUI build) over the project's opencv-python-headless and needs torchvision.
#   bash scripts/yolo-venv.sh [DIR]        (default .venv-yolo; about 1 min, a second run with the stamp is instant)
# Versions are pinned so that every timing is of the same code: torch 2.13.0 (the CPU build where pip finds it:
# this machine's wheel folder, or PIP_EXTRA_INDEX_URL=https://download.pytorch.org/whl/cpu elsewhere),
# torchvision 0.28.0, ultralytics 8.4.190.
set -euo pipefail
top="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
dir="${1:-$top/.venv-yolo}"
pins=(torch==2.13.0 torchvision==0.28.0 ultralytics==8.4.190)
stamp="$dir/.pins"
if [ -x "$dir/bin/python" ] && [ "$(cat "$stamp" 2>/dev/null)" = "${pins[*]}" ]; then
  echo "yolo-venv: $dir is up to date (${pins[*]})"
  exit 0
fi
PY="${PYTHON:-python3.11}"
command -v "$PY" >/dev/null 2>&1 || PY=python3
"$PY" -m venv "$dir"
"$dir/bin/pip" install --quiet --disable-pip-version-check "${pins[@]}"
"$dir/bin/python" -c 'import ultralytics, torch; print("yolo-venv: ultralytics", ultralytics.__version__, "torch", torch.__version__)'
echo "${pins[*]}" > "$stamp"
