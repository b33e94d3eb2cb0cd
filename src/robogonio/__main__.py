"""``python -m robogonio``: the command line (``robogonio.cli``)."""

import sys

from robogonio.cli import main

sys.exit(main())
