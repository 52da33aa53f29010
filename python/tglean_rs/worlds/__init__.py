"""Physics worlds of the paper's robots: the 2D mobile agent of Experiment 1
(:class:`Mobile2D`, rapier2d) and the humanoid upper body of Experiment 2 (:class:`Humanoid`,
rapier3d)."""

from tglean_rs.worlds.humanoid import Humanoid
from tglean_rs.worlds.mobile2d import Mobile2D

__all__ = ["Humanoid", "Mobile2D"]
