"""``python -m cosim.cli``: the console script."""

import sys

from cosim.cli import main

sys.exit(main())
