"""``python -m rzjax.train``: the command line ``rzjax.train_cli`` on top of this package."""

import sys

from rzjax.train_cli import main

sys.exit(main())
