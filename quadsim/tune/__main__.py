"""``python -m quadsim.tune``."""

import quadsim.cli  # noqa: F401  (first: an interrupt during the slower imports below is one line)
import sys

from quadsim.tune.command import main

if __name__ == "__main__":
    sys.exit(main())
