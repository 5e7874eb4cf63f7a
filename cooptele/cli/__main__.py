"""``python -m cooptele.cli``."""

import sys

from cooptele.cli import app

sys.exit(app())
