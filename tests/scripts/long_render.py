"""A render long enough to interrupt: prints 'rendering' when the C++ work starts."""

import sys

from hybridvr.cli import main

print("rendering", flush=True)
sys.exit(main(["demo", "--tets", "100000", "--size", "1024x1024", "--samples", "4000", "-o", sys.argv[1]]))
