"""``python -m cooptele.cli``."""

import sys

from cooptele.cli import main

sys.exit(main())
