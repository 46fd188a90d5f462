"""The whole performance benchmark; the same as ``testbed bench``.

    python benchmarks/bench.py [--quick] [--json]
"""

import sys

from testbed.cli import main

sys.exit(main(["bench", *sys.argv[1:]]))
