"""Type stubs of the extension module tglean_rs._core (hand-maintained)."""

__version__: str
__build__: str  # the git commit built from (12 hex digits) or "unknown"

class ConfigError(ValueError): ...
class ShapeError(ValueError): ...
class NonFiniteError(ValueError): ...
class RangeError(ValueError): ...
class CheckpointError(ValueError): ...

def _real_array(value: Any, name: str) -> Any:
    """``value`` as a float64 array under the bindings' checks (a TypeError naming ``name``
    for bools, strings, complex values, None, masked values), for wrappers that convert arrays
    themselves before the bindings see them."""

# --- PV-RNN (rust/py/network.rs) ---
from os import PathLike
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as _np
import numpy.typing as _npt

_Path = Union[str, "PathLike[str]"]
_F32 = _npt.NDArray[_np.float32]
_F64 = _npt.NDArray[_np.float64]

class NetworkConfig:
    """Network sizes (bottom layer first), meta-priors, softmax coding, training settings."""

    @staticmethod
    def experiment1() -> NetworkConfig: ...
    @staticmethod
    def experiment2() -> NetworkConfig: ...
    @staticmethod
    def from_toml(path: _Path) -> NetworkConfig: ...
    @staticmethod
    def from_toml_str(text: str) -> NetworkConfig: ...
    def to_toml(self) -> str: ...
    @property
    def d(self) -> List[int]: ...
    @property
    def z(self) -> List[int]: ...
    @property
    def tau(self) -> List[float]: ...
    @property
    def w(self) -> List[float]: ...
    @property
    def w1(self) -> float: ...
    @property
    def dims(self) -> int: ...
    @property
    def bins(self) -> int: ...
    @property
    def raw_range(self) -> Tuple[float, float]: ...
    @property
    def train(self) -> Dict[str, Any]:
        """{"lr", "beta1", "beta2", "adam_eps", "epochs", "save_every"}."""
    def with_train(
        self,
        lr: Optional[float] = None,
        beta1: Optional[float] = None,
        beta2: Optional[float] = None,
        adam_eps: Optional[float] = None,
        epochs: Optional[int] = None,
        save_every: Optional[int] = None,
    ) -> NetworkConfig:
        """A copy with the given ``[train]`` settings changed."""
    def __reduce__(self) -> Tuple[Callable[[str], NetworkConfig], Tuple[str]]:
        """Pickling and ``copy`` go through :meth:`to_toml` / :meth:`from_toml_str`."""

class Network:
    """A PV-RNN: train, generate, save/load, import of LibPvrnn checkpoints."""

    def __init__(self, config: NetworkConfig, seed: int = 0) -> None: ...
    @staticmethod
    def from_libpvrnn(directory: _Path, config: Optional[NetworkConfig] = None) -> Network:
        """The authors' checkpoint (its ``parameters/`` or the run directory holding it); tau and
        w from ``config`` (default Experiment 1's); ``epoch`` starts at 0 (not stored there)."""
    @staticmethod
    def load(path: _Path) -> Network: ...
    def save(self, path: _Path, optimizer: bool = True, posterior: bool = True) -> None:
        """Writes the checkpoint atomically (a new file renamed over the old; its mode kept, a
        link written through); a read-only file, or one this user cannot write, raises
        PermissionError; a target that is no regular file (a device, pipe or socket) OSError."""
    def train(
        self,
        data: _npt.ArrayLike,
        epochs: Optional[int] = None,
        callback: Optional[Callable[[int, float, List[float]], Optional[bool]]] = None,
        callback_every: int = 100,
        progress: bool = False,
        checkpoint: Optional[_Path] = None,
        save_every: Optional[int] = None,
        lengths: Optional[Sequence[int]] = None,
    ) -> Dict[str, Any]:
        """Returns {"epoch": list[int], "rec_err": (epochs,), "kld": (epochs, layers)}.
        ``lengths``: each sequence's length; the rows after its end are padding (NaN allowed)
        left out of the free energy. A run stopped by Ctrl-C, divergence or a checkpoint that
        cannot be written raises with ``.curve``, the epochs that ran (their state is kept)."""
    def posterior(self, eps_scale: float = 1.0, seed: int = 0) -> Dict[str, Any]:
        """{"x", "softmax", "layers": [{"d", "mu_p", "sigma_p", "mu_q", "sigma_q", "kl"}], "lengths"}:
        "lengths" is each sequence's trained length when some were shorter (rows past an end come
        from an A training never updates: 0, or an imported network's), else None."""
    def prior(self, steps: int, eps_scale: float = 1.0, seed: int = 0, samples: int = 1) -> Dict[str, Any]:
        """{"x", "softmax", "layers": [{"d", "mu_p", "sigma_p"}]}."""
    def parameters(self) -> Dict[str, _F32]: ...
    def latent(self) -> List[Tuple[_F32, _F32]]: ...
    @property
    def config(self) -> NetworkConfig: ...
    @config.setter
    def config(self, config: NetworkConfig) -> None:
        """Changes the training settings only (``net.config = net.config.with_train(lr=1e-4)``)."""
    @property
    def epoch(self) -> int:
        """Epochs trained by this package (an imported network starts at 0)."""
    @property
    def provenance(self) -> Optional[str]:
        """For a network imported by ``from_libpvrnn`` (kept through training and checkpoints):
        "imported from the authors' library (LibPvrnn) checkpoint DIR", DIR absolute; None for
        one made here."""
    @property
    def trained_lengths(self) -> Optional[List[int]]:
        """The lengths its posterior was trained on when some were shorter (else None)."""
    @property
    def seed(self) -> int: ...
    @property
    def n_params(self) -> int: ...

# --- error regression (rust/py/regress.rs) ---
class StepResult:
    """One planning/inference call; sample ``best``'s arrays unless plural."""

    plan: _F64
    plans: _F64
    best: int
    free_energy: float
    free_energies: _F64
    evidence_fe: float
    expected_fe: float
    evidence_rec: float
    expected_rec: float
    evidence_kl: _F64
    expected_kl: _F64
    z_info: _F64
    distal_p: Optional[_F64]
    distal_step: Optional[float]
    stop: bool
    gamma: float
    expected_goal: _F64
    goal_x: float
    category: Optional[str]
    category_confidence: float
    category_probs: Optional[_F64]
    next_sensory: Optional[_F64]
    smoothed: Optional[_F64]
    iterations: int
    window_start: int
    past: int
    current: int

class Planner:
    """Online goal-directed planning. With ``samples > 1`` and ``commit`` (the default) the first
    call's best sample is executed throughout and, from the second call on, optimised alone
    (results then hold one sample); ``reset`` brings the whole batch back. With ``ttm > 0`` the
    stop rule fires early in the closed loop (the distal marker moves ahead of the arrival):
    run such episodes with ``run_episode(..., stop=False)``. A planner holds a copy of the
    network's weights taken when it is built: after training the network further, build a new
    one. It keeps only the window's observed rows, so it can run for as long as a robot does."""

    def __init__(
        self,
        network: Network,
        window: int = 70,
        iterations: int = 500,
        lr: float = 0.04,
        samples: int = 1,
        ttm: float = 0.0,
        seed: int = 0,
        kappa: Optional[float] = None,
        distal_threshold: float = 0.5,
        sensory_dims: Optional[Sequence[int]] = None,
        goal_dims: Optional[Sequence[int]] = None,
        marker_dim: Optional[int] = None,
        smooth: bool = False,
        time_budget: Optional[float] = None,
        calibrated_decode: bool = False,
        dim_weights: Optional[Sequence[float]] = None,
        prior_init: bool = False,
        threads: int = 1,
        commit: bool = True,
    ) -> None: ...
    def step(
        self,
        observation: _npt.ArrayLike,
        goal: _npt.ArrayLike,
        iterations: Optional[int] = None,
        time_budget: Optional[float] = None,
    ) -> StepResult:
        """Appends ``observation`` and plans toward ``goal`` (releases the GIL; Ctrl-C ends it
        with KeyboardInterrupt). A sample whose posterior diverges (a step size or TTM weight
        too large) starts the next call from A = 0; when every sample diverges the call raises
        NonFiniteError instead of returning a NaN plan."""
        ...
    def reset(self) -> None: ...
    @property
    def sensory_dims(self) -> List[int]: ...
    @property
    def goal_dims(self) -> List[int]: ...
    @property
    def window(self) -> int: ...
    @property
    def smooth(self) -> bool: ...
    @property
    def commit(self) -> bool: ...
    @property
    def calibrated_decode(self) -> bool: ...
    @property
    def dim_weights(self) -> Optional[List[float]]: ...
    @property
    def observed(self) -> int: ...

class GoalInferencer:
    """Online goal inference from observed sensory dims only: ``step(observation)`` appends one
    observation and returns the inferred goal; ``run(observations)`` does a whole recorded
    trajectory from a fresh episode; ``reset()`` starts a new episode (A = 0, the seed's
    noise). ``samples`` posterior samples, the lowest-free-energy one reported; ``restarts``
    of them (the previous step's worst) re-initialised at each step. Like a Planner, it holds
    a copy of the network's weights taken when it is built."""

    def __init__(
        self,
        network: Network,
        window: int = 70,
        iterations: int = 500,
        lr: float = 0.04,
        samples: int = 1,
        seed: int = 0,
        kappa: Optional[float] = None,
        distal_threshold: float = 0.5,
        observed_dims: Optional[Sequence[int]] = None,
        goal_dims: Optional[Sequence[int]] = None,
        marker_dim: Optional[int] = None,
        time_budget: Optional[float] = None,
        calibrated_decode: bool = False,
        dim_weights: Optional[Sequence[float]] = None,
        restarts: int = 0,
        threads: int = 1,
    ) -> None: ...
    def step(
        self,
        observation: _npt.ArrayLike,
        iterations: Optional[int] = None,
        time_budget: Optional[float] = None,
    ) -> StepResult:
        """Appends ``observation`` (the observed dims) and infers the goal (releases the GIL;
        Ctrl-C ends it with KeyboardInterrupt). Diverging samples as in :meth:`Planner.step`:
        NonFiniteError when every sample diverges."""
        ...
    def run(
        self, observations: _npt.ArrayLike, callback: Optional[Callable[[StepResult], Optional[bool]]] = None
    ) -> List[StepResult]:
        """Every step of a recorded trajectory from a fresh episode; ``callback(result)`` after
        each step (progress); returning False (the bool) ends the run there."""
        ...
    def reset(self) -> None: ...
    @property
    def observed_dims(self) -> List[int]: ...
    @property
    def calibrated_decode(self) -> bool: ...
    @property
    def dim_weights(self) -> Optional[List[float]]: ...

def regress_sequence(
    network: Network,
    sequence: _npt.ArrayLike,
    observed_dims: Optional[Sequence[int]] = None,
    goal_dims: Optional[Sequence[int]] = None,
    marker_dim: Optional[int] = None,
    iterations: int = 500,
    lr: float = 0.04,
    samples: int = 1,
    seed: int = 0,
    kappa: Optional[float] = None,
    distal_threshold: float = 0.5,
    time_budget: Optional[float] = None,
    calibrated_decode: bool = False,
    dim_weights: Optional[Sequence[float]] = None,
    prior_init: bool = False,
    threads: int = 1,
) -> StepResult:
    """Offline posterior inference of a recorded ``sequence`` (steps, len(observed_dims)): one
    window covering it, every row observed in ``observed_dims`` (default: every dim), no goal
    (the spec's whole-sequence regression; evidence free energy of eq. 13). The result's window
    is the sequence (``past`` = steps, ``expected_fe`` 0): ``plan`` its reconstruction,
    ``expected_goal`` the goal per row, ``goal_x`` / ``category`` at the last row (NaN / None when the
    network has no goal dims: ``goal_dims`` defaults to Experiment 1's on a 5-dim network,
    else none). Ctrl-C ends it with KeyboardInterrupt."""
    ...

# --- 2D mobile agent world (rust/py/world2d.rs) ---
import numpy as np
import numpy.typing as npt

class Mobile2D:
    """The rapier2d world of Experiment 1: workspace [0,1]^2, obstacle, agent ball."""

    def __init__(self) -> None: ...
    def reset(self, x: float = 0.5, y: float = 0.1, heading: float = 0.0) -> None: ...
    def step_heading(self, heading: float, speed: float) -> npt.NDArray[np.float64]: ...
    def step_toward(self, x: float, y: float, max_step: float = 0.025) -> npt.NDArray[np.float64]: ...
    def step_goto(
        self, x: float, y: float, speed: float = 0.025, slow_to_stop: bool = False
    ) -> npt.NDArray[np.float64]: ...
    def observe(self) -> npt.NDArray[np.float64]: ...
    def positions(self) -> npt.NDArray[np.float64]: ...
    def overlaps_at(self, x: float, y: float) -> bool:
        """True where the agent cannot be: in the obstacle or a wall, or outside the workspace."""
    @property
    def position(self) -> tuple[float, float]: ...
    @property
    def heading(self) -> float: ...
    @property
    def speed(self) -> float: ...
    @property
    def collided(self) -> bool: ...

def mobile2d_dataset(name: str, seed: int = 0) -> npt.NDArray[np.float64]: ...
def mobile2d_dataset_names() -> list[str]: ...
# ---------------------------------------------------------------- humanoid (Experiment 2 world)
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

class HumanoidWorld:
    """The simulated humanoid (rapier3d); goal = g_alpha in [-1, 1] (place) or None (swing)."""
    def __init__(
        self,
        object_xy: Sequence[float],
        goal: Optional[float] = None,
        tracking_noise: float = 0.0,
        noise_seed: int = 0,
    ) -> None: ...
    def step(self, targets: Sequence[float]) -> None: ...
    def observe(self) -> Dict[str, Any]: ...
    def link_poses(self) -> np.ndarray: ...
    def joint_angles(self) -> np.ndarray: ...
    @property
    def steps(self) -> int: ...
    def diagnostics(self) -> Tuple[float, float]: ...
    def grasp_events(self) -> List[Tuple[int, bool]]: ...

def humanoid_teach(object_xy: Sequence[float], goal: Optional[float] = None) -> Dict[str, Any]: ...
def humanoid_dataset(
    seed: int = 0,
    n_place: int = 120,
    n_swing: int = 80,
    threads: int = 2,
    tracking_noise: float = 0.0,
) -> Dict[str, Any]: ...
def humanoid_constants() -> Dict[str, Any]: ...

def _request_stop(on: bool) -> None:
    """Asks every running training, planning and inference call (on any thread) to end after its
    current epoch or iteration with KeyboardInterrupt, and every call that starts while it is
    set to raise at once (True); or clears the request (False)."""
