"""``python -m hybridvr.viewer [FILE] [OPTIONS]``: the same as ``hybridvr view [FILE] [OPTIONS]``."""

import sys

from ..cli import main

if __name__ == "__main__":
    sys.exit(main(["view", *sys.argv[1:]]))
