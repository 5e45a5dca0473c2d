"""``python -m sitl <command>``: see :mod:`sitl.cli`."""

from sitl.cli import main

raise SystemExit(main())
