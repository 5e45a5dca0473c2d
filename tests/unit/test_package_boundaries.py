"""The packages' boundaries, read from their sources (every import statement, at any depth): the flight code
never imports the simulator, the training or the test harness, as on a real drone where none of them is there."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

# package -> top-level packages of this repository it must never import
FORBIDDEN = {
    "companion": {"sitl", "training", "harness", "bench", "tests"},
    "mavlink_bridge": {"sitl", "companion", "training", "harness", "bench", "tests"},
    "configs": {"sitl", "companion", "mavlink_bridge", "training", "harness", "bench", "tests"},
    "sitl": {"companion", "training", "harness", "bench", "tests"},
    "training": {"harness", "bench", "tests"},
}
# the companion's demo commands (``python -m companion demo``, ``square``) start the SITL as another process and
# score it through the harness: they never run in the flight process (``python -m companion run``)
ALLOWED = {"companion/cli.py": {"harness"}, "companion/square.py": {"harness"}}


def imported_packages(path: Path) -> set[str]:
    """The top-level names of every absolute import in a Python source (``import a.b``, ``from a.b import c``)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module.split(".")[0])
    return out


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_no_forbidden_imports(package: str) -> None:
    files = sorted((REPO / package).rglob("*.py"))
    assert len(files) >= 3, f"{package}: no sources found"
    bad = {}
    for f in files:
        rel = f.relative_to(REPO).as_posix()
        bad[rel] = sorted((imported_packages(f) & FORBIDDEN[package]) - ALLOWED.get(rel, set()))
    bad = {f: names for f, names in bad.items() if names}
    assert not bad, bad


def test_the_reader_sees_every_import_form(tmp_path) -> None:
    src = tmp_path / "m.py"
    src.write_text("import os, sitl.geo\nfrom training.metrics import evaluate\nfrom . import x\n"
                   "def f():\n    from harness import ports\n    import companion.frames as fr\n")
    assert imported_packages(src) == {"os", "sitl", "training", "harness", "companion"}
