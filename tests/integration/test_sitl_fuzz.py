"""Fuzzing the SITL's MAVLink endpoint (``harness.mavlink_fuzz.fuzz_sitl``): CRC-valid MAVLink 2 frames of every
message it decodes (fields at their extremes, NaN and infinities, random payload bytes with the CRC recomputed)
sent over UDP into an in-process SITL of each personality, on the ground and disarmed.

- Frames addressed to another system change nothing, nor do valid ones that would (a parameter set within its
  range, an arm, two mode changes, a mission upload): parameters, mission, mode and arming are as before.
- Frames addressed to it, but never a valid arm command: no handler raises (the endpoint would log "dropped"), the
  vehicle stays disarmed on the ground, every parameter stays within its range, and the SITL still answers.

The long version (100,000 frames) is ``bench/faults.py``."""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("JSBSIM_DEBUG", "0")

import pytest  # noqa: E402

from harness.mavlink_fuzz import fuzz_sitl  # noqa: E402

pytestmark = [pytest.mark.integration, pytest.mark.timeout(240)]
N_FRAMES = 3000  # per phase and personality


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_fuzzed_frames_change_nothing_or_are_refused(personality) -> None:
    r = fuzz_sitl(personality, N_FRAMES)
    assert r.misaddressed > 0.8 * N_FRAMES and r.addressed > 0.8 * N_FRAMES, r
    assert not r.changed_by_misaddressed
    assert not r.handler_errors, r.handler_errors[:5]
    assert not r.armed and abs(r.altitude_m) < 0.5, r
    assert not r.params_out_of_range, r.params_out_of_range
    assert r.rx_count > N_FRAMES and r.answers, r
