"""Physics worlds of the paper's robots (Experiment 1: the 2D mobile agent)."""

from tglean_rs.worlds.mobile2d import Mobile2D

__all__ = ["Mobile2D"]
