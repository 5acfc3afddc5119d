"""``python -m flatforce`` is the ``flatforce`` command."""

import sys

from .cli import main

sys.exit(main())
