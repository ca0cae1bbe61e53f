"""``python -m xrayjoints``."""

import sys

from .cli import main

sys.exit(main())
