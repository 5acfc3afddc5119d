"""``python -m flatforce`` is the ``flatforce`` command."""

import sys

from .app.cli import main

sys.exit(main())
