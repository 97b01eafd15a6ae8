"""A render long enough to interrupt: prints 'rendering' when the C++ work starts. It
should take a minute or more on one core, so that a faster renderer still gets
interrupted (the demo's transfer function skips most of its cells)."""

import sys

from hybridvr.cli import main

print("rendering", flush=True)
sys.exit(main(["demo", "--tets", "100000", "--size", "1024x1024", "--samples", "40000", "-o", sys.argv[1]]))
