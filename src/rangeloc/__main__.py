"""``python -m rangeloc``: the same as the ``rangeloc`` command."""

import sys

from .cli import main

sys.exit(main())
