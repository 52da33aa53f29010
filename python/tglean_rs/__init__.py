"""tglean_rs: T-GLean goal-directed planning and goal inference on PV-RNN, with a Rust core.

Main entry points: :class:`NetworkConfig`, :class:`Network` (train, generate, save/load, import
of the authors' LibPvrnn checkpoints) and :mod:`tglean_rs.worlds` (the physics worlds).
"""

from tglean_rs._core import (
    __version__,
    CheckpointError,
    ConfigError,
    Network,
    NetworkConfig,
    NonFiniteError,
    RangeError,
    ShapeError,
)

__all__ = [
    "__version__",
    "CheckpointError",
    "ConfigError",
    "Network",
    "NetworkConfig",
    "NonFiniteError",
    "RangeError",
    "ShapeError",
]
