"""tglean_rs: T-GLean goal-directed planning and goal inference on PV-RNN, with a Rust core.

Main entry points: :class:`NetworkConfig`, :class:`Network` (train, generate, save/load, import
of the authors' LibPvrnn checkpoints), :class:`Planner` and :class:`GoalInferencer` (online error
regression), :func:`regress_sequence` (offline regression of a recorded sequence),
:func:`shipped_network` (the checkpoints in the package) and :mod:`tglean_rs.worlds` (the physics
worlds).
"""

from tglean_rs._core import (
    __build__,
    __version__,
    CheckpointError,
    ConfigError,
    GoalInferencer,
    Network,
    NetworkConfig,
    NonFiniteError,
    Planner,
    RangeError,
    ShapeError,
    StepResult,
    regress_sequence,
)
from tglean_rs.episode import Episode, run_episode
from tglean_rs.shipped import shipped_network

__all__ = [
    "__build__",
    "__version__",
    "CheckpointError",
    "ConfigError",
    "Episode",
    "GoalInferencer",
    "Network",
    "NetworkConfig",
    "NonFiniteError",
    "Planner",
    "RangeError",
    "ShapeError",
    "StepResult",
    "regress_sequence",
    "run_episode",
    "shipped_network",
]
