"""``python -m reefscout``: the same command line as ``reefscout``."""

import sys

from reefscout.cli import main

if __name__ == "__main__":
    sys.exit(main())
