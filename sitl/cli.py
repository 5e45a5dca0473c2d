"""Command line of the simulator. Each sub-command lives in its own module and registers its arguments.

- ``run``: the SITL (dynamics, autopilot, sensors, camera, MAVLink endpoint) until SIGINT/SIGTERM: :mod:`sitl.run`.
- ``snapshot``: render one camera frame of a world from a pose to a PNG: :mod:`sitl.camera.snapshot`.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# sub-command -> module exposing add_arguments(parser) and main(args) -> int
COMMANDS: dict[str, tuple[str, str]] = {
    "run": ("sitl.run", "run the simulator until SIGINT/SIGTERM"),
    "snapshot": ("sitl.camera.snapshot", "render one camera frame of a world to a PNG"),
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sitl", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    modules = {}
    for name, (modname, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text)
        try:
            mod = importlib.import_module(modname)
        except ImportError as exc:  # a sub-command whose module cannot load must not break the others
            p.set_defaults(_import_error=f"{name}: cannot load {modname}: {exc}")
            continue
        mod.add_arguments(p)
        modules[name] = mod
    args = parser.parse_args(argv)
    err = getattr(args, "_import_error", None)
    if err:
        print(err, file=sys.stderr)
        return 2
    return int(modules[args.command].main(args) or 0)
