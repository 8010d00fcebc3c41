"""Entry point of ``python -m solvers``."""

import sys

from .cli import main

sys.exit(main())
