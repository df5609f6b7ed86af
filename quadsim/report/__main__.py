"""``python -m quadsim.report``."""

import sys

from quadsim.report.command import main

if __name__ == "__main__":
    sys.exit(main())
