"""``python -m reefscout.cli``: the same command line as ``reefscout``."""

from . import main

if __name__ == "__main__":
    main()
