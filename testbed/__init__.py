"""Reaction wheel alignment identification testbed (MuJoCo truth, analytic twin, NME planners)."""

import os

# The work here is many tiny (<= 12x12) linear-algebra calls; OpenBLAS threads only add
# overhead to those (about 6x slower on 2 cores). Respect a value the user has set.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
