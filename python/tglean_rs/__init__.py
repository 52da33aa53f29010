"""tglean_rs: T-GLean goal-directed planning and goal inference on PV-RNN, with a Rust core."""

from tglean_rs._core import (
    __version__,
    CheckpointError,
    ConfigError,
    NonFiniteError,
    RangeError,
    ShapeError,
)

__all__ = [
    "__version__",
    "CheckpointError",
    "ConfigError",
    "NonFiniteError",
    "RangeError",
    "ShapeError",
]
