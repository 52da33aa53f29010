"""tglean_rs: T-GLean goal-directed planning and goal inference on PV-RNN, with a Rust core.

Main entry points: :class:`NetworkConfig`, :class:`Network` (train, generate, save/load, import
of the authors' LibPvrnn checkpoints) and :mod:`tglean_rs.worlds` (the physics worlds).
"""

from tglean_rs._core import (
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
)
from tglean_rs.episode import Episode, run_episode

__all__ = [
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
    "run_episode",
]
