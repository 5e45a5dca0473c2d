"""``python -m companion <command>``: see :mod:`companion.cli`."""

from companion.cli import main

raise SystemExit(main())
