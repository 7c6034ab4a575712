"""``python -m cell`` is the ``cell`` command (used to start twins as subprocesses)."""

import sys

from cell.cli import main

sys.exit(main())
