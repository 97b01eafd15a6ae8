"""``python -m hybridvr.cli``: the ``hybridvr`` command."""

import sys

from . import main

sys.exit(main())
