"""``python -m sitl <command>``: see :mod:`sitl.cli`."""

from sitl.stop_signal import install

install()  # before the heavy imports: a SIGINT/SIGTERM during them stops the run (see sitl.stop_signal)

from sitl.cli import main  # noqa: E402

raise SystemExit(main())
