"""``python -m cooptele``: the ``cooptele`` command, where its entry point is not installed."""

import sys

from cooptele.cli import main

sys.exit(main())
