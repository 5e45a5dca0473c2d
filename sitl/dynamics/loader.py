"""Write a JSBSim root folder for a vehicle and load it safely.

A JSBSim model with an XML content error raises inside ``load_model`` and the half-built ``FGFDMExec`` then
segfaults when destroyed (a JSBSim pitfall). So every model is first loaded in a child process; the
parent only builds its own ``FGFDMExec`` once the child reported success, and otherwise raises
:class:`ModelLoadError` carrying JSBSim's message.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("JSBSIM_DEBUG", "0")  # silence the banner; must precede any FGFDMExec

import jsbsim  # noqa: E402

from configs.vehicle import VehicleConfig  # noqa: E402
from sitl.dynamics.model_xml import aircraft_xml  # noqa: E402

_VALIDATED: set[tuple[str, str]] = set()

_CHILD = r"""
import os, sys
os.environ["JSBSIM_DEBUG"] = "0"
import jsbsim
root, name = sys.argv[1], sys.argv[2]
fdm = jsbsim.FGFDMExec(root)
fdm.set_debug_level(0)
try:
    ok = fdm.load_model(name)
except Exception as exc:  # the half-loaded FGFDMExec would segfault on destruction: leave without it
    sys.stderr.write(f"{type(exc).__name__}: {exc}\n"); sys.stderr.flush(); os._exit(2)
if not ok:
    sys.stderr.write("load_model returned False (no such aircraft file?)\n"); sys.stderr.flush(); os._exit(3)
sys.stdout.flush(); os._exit(0)
"""


class ModelLoadError(RuntimeError):
    """The JSBSim model could not be loaded (the message holds JSBSim's reason)."""


def write_root(v: VehicleConfig, base_dir: str | Path | None = None) -> Path:
    """Write ``<root>/aircraft/<name>/<name>.xml`` for ``v``; ``root`` is named by the content hash (reused)."""
    xml = aircraft_xml(v)
    digest = hashlib.sha256(xml.encode()).hexdigest()[:16]
    base = Path(base_dir) if base_dir is not None else Path(tempfile.gettempdir()) / "uav_sitl_jsbsim"
    root = base / f"{v.name}_{digest}"
    path = root / "aircraft" / v.name / f"{v.name}.xml"
    if not path.is_file() or path.read_text() != xml:
        path.parent.mkdir(parents=True, exist_ok=True)
        for sub in ("engine", "systems"):
            (root / sub).mkdir(exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(xml)
        os.replace(tmp, path)  # atomic: concurrent writers of the same content never expose a half file
    return root


def validate_model(root: str | Path, name: str, timeout_s: float = 30.0) -> None:
    """Load ``name`` from ``root`` in a child process; raise :class:`ModelLoadError` if JSBSim refuses it."""
    key = (str(Path(root).resolve()), name)
    if key in _VALIDATED:
        return
    env = dict(os.environ, JSBSIM_DEBUG="0")
    try:
        res = subprocess.run([sys.executable, "-c", _CHILD, str(root), name], capture_output=True, text=True,
                             timeout=timeout_s, env=env)
    except subprocess.TimeoutExpired:
        raise ModelLoadError(f"JSBSim model {name!r} in {root}: loading timed out after {timeout_s:g} s") from None
    if res.returncode != 0:
        why = (res.stderr.strip().splitlines() or ["(no message)"])[-1]
        if res.returncode < 0:
            why = f"child killed by signal {-res.returncode}; {why}"
        raise ModelLoadError(f"JSBSim model {name!r} in {root} does not load: {why}")
    _VALIDATED.add(key)


def create_fdm(root: str | Path, name: str, dt_s: float) -> jsbsim.FGFDMExec:
    """Validate in a child process, then build and load the ``FGFDMExec`` here (no IC applied yet)."""
    validate_model(root, name)
    fdm = jsbsim.FGFDMExec(str(root))
    fdm.set_debug_level(0)
    fdm.set_dt(dt_s)  # before load_model: filters (the motor lag) compute their coefficients from dt at load
    if not fdm.load_model(name):
        raise ModelLoadError(f"JSBSim model {name!r} in {root} did not load in the parent")
    return fdm
