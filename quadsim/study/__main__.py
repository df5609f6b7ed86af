"""``python -m quadsim.study``."""

import quadsim.cli  # noqa: F401  (first: an interrupt during the slower imports below is one line)
import sys

from quadsim.study.command import main

if __name__ == "__main__":
    sys.exit(main())
