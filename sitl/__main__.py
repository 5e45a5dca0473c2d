"""``python -m sitl <command>``: see :mod:`sitl.cli`."""

import os

from sitl.stop_signal import install

install()  # before the heavy imports: a SIGINT/SIGTERM during them stops the run (see sitl.stop_signal)
os.write(2, b"sitl: starting\n")  # from here on SIGINT / SIGTERM stop it cleanly

from sitl.cli import main  # noqa: E402

raise SystemExit(main())
