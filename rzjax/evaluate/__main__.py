"""``python -m rzjax.evaluate``: the command line ``rzjax.evaluate_cli`` on top of this package."""

import sys

from rzjax.evaluate_cli import main

sys.exit(main())
