"""Reaction wheel alignment identification testbed (MuJoCo truth, analytic twin, NME planners)."""
