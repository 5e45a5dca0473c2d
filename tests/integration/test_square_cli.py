"""``python -m companion square`` on failure: a JSON summary saying why, a non-zero exit, and no SITL left behind."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.timeout(120)
def test_demo_fails_cleanly_when_the_sitl_cannot_start(tmp_path):
    log = tmp_path / "sitl.log"
    r = subprocess.run([sys.executable, "-m", "companion", "square", "--world", str(tmp_path / "missing.yaml"),
                        "--sitl-log", str(log)], cwd=REPO, capture_output=True, text=True, timeout=100,
                       env={**os.environ, "JSBSIM_DEBUG": "0"})
    assert r.returncode == 1, r.stderr[-2000:]
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["result"] == "failed" and "SITL exited" in summary["error"]
    assert summary["max_error_m"] is None  # strict JSON: not measured = null
    assert "missing.yaml" in log.read_text()
    assert "sitl stopped" in r.stderr


def test_demo_refuses_bad_arguments():
    r = subprocess.run([sys.executable, "-m", "companion", "square", "--altitude", "500"], cwd=REPO,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--altitude" in r.stderr
