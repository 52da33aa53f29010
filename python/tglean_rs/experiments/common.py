"""Shared pieces of the Experiment 1 scripts: results writing, metrics, parallel training and
closed-loop episodes.

Every experiment writes into its output directory:
- ``<name>.csv``: one row per trial (the raw numbers every summary is computed from);
- ``<name>.json``: the configuration, seeds, package version, timing and the summary;
- figures (PNG) and, where the paper shows motion, a GIF.
"""

from __future__ import annotations

import csv
import errno
import json
import os
import platform
import stat
import time
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any, Callable, Dict, Iterable, Iterator, List, Optional, Sequence

import numpy as np

import tglean_rs
from tglean_rs import Network, NetworkConfig, Planner, _core, run_episode, shipped
from tglean_rs.worlds import Mobile2D
from tglean_rs.worlds import mobile2d

#: Where the shipped checkpoints live, and which they are.
DATA_DIR, SHIPPED = shipped.DATA_DIR, shipped.SHIPPED
#: Goal line and its range (the NRMSD normaliser of reaching).
GOAL_Y = 0.9
GOAL_RANGE = 0.6
#: Goal vectors (goal x, category) of Experiment 1.
REACH, CW, CCW = 1.0, 0.0, -1.0
#: Rows of dataset ``a`` holding the teaching cycles.
A_CCW_ROW, A_CW_ROW = 25, 26
#: Default worker count: the machine's cores (2 here).
WORKERS = max(1, min(2, os.cpu_count() or 1))


def workers() -> int:
    """Worker threads for independent networks/episodes (``TGLEAN_WORKERS`` overrides: a whole
    number >= 1, else a ValueError naming it)."""
    given = os.environ.get("TGLEAN_WORKERS")
    if given is None:
        return WORKERS
    try:
        n = int(given)
    except ValueError:
        n = 0
    if n < 1:
        raise ValueError(f"TGLEAN_WORKERS = {given!r}: want a whole number of threads >= 1")
    return n


def check_seeds(name: str, base: int, count: int) -> None:
    """A run seeds ``count`` generators ``base``, ``base + 1``, ...; a ValueError naming the
    setting ``name`` when the last of them would not fit in 64 bits (the bindings would name
    only ``seed``)."""
    if base + count - 1 > 2**64 - 1:
        raise ValueError(f"{name} = {base}: this run seeds {base} .. {base + count - 1}, "
                         f"and a seed is at most 2**64 - 1 (so {name} <= {2**64 - count})")


def output_dir(path: Any) -> Path:
    """Makes the output directory ``path`` (and its parents) and returns it; a clear
    NotADirectoryError naming the file in the way when ``path`` or one of its parents is a
    file (``mkdir`` says only "File exists")."""
    if str(path) == "":
        raise ValueError("output directory: an empty name (give a directory; . for the current one)")
    out = Path(path)
    for p in [out, *out.parents]:
        if p.exists() and not p.is_dir():
            what = "is a file" if p == out else f"is a file, so {out} cannot be made"
            raise NotADirectoryError(f"output directory {out}: {p} {what}")
    out.mkdir(parents=True, exist_ok=True)
    return out


class Results:
    """Collects trial rows and a summary, writes ``<name>.csv`` and ``<name>.json`` in ``out``.

    The JSON's ``status`` is ``"incomplete"`` from the start (it is written at once, replacing
    a previous run's, whose CSV is emptied) until :meth:`finish` or a
    :meth:`write_with_figures` that draws to its end make it ``"complete"``: a run that was
    interrupted or failed never leaves a JSON that looks finished, nor another run's."""

    def __init__(self, out: Path, name: str, config: Dict[str, Any], started: Optional[float] = None):
        """``started``: the run's ``time.perf_counter()`` at its start, when the results are
        made after some of its work (the default: now)."""
        self.out = output_dir(out)
        self.name = name
        self.config = dict(config)
        self.rows: List[Dict[str, Any]] = []
        self.summary: Dict[str, Any] = {}
        self.timing: Dict[str, float] = {}
        self.files: List[str] = []
        self.status = "incomplete"
        self._t0 = time.perf_counter() if started is None else started
        self._wall0 = time.time() - (time.perf_counter() - self._t0)
        # the incomplete JSON first (a previous run's never outlives its rows); unwritable
        # results and a bad TGLEAN_WORKERS are found here, not after the run
        self.write()
        stale = self.out / f"{self.name}.csv"
        if stale.exists():  # emptied in place (its mode and links kept), not removed
            with replacing(stale, newline=""):
                pass

    def finish(self) -> Path:
        """Marks the run complete and writes it."""
        self.status = "complete"
        return self.write()

    def add(self, **row: Any) -> None:
        self.rows.append(row)

    def time(self, key: str, seconds: float) -> None:
        self.timing[key] = round(float(seconds), 3)

    def file(self, path: Path) -> Path:
        self.files.append(Path(path).name)
        return Path(path)

    def write_with_figures(self, draw: Callable[[], Any], timing_key: Optional[str] = None) -> Any:
        """Writes the tables, then runs ``draw`` (the figures and animations, each registered
        with :meth:`file`) and writes them again with its files; returns what ``draw`` returns.
        A figure that fails or is interrupted (Ctrl-C) leaves the tables of the run on disk,
        the JSON naming the failure as ``figures_error``, and the exception goes on.
        ``timing_key``: the timing entry for the figures' seconds."""
        self.write()
        t0 = time.perf_counter()
        try:
            made = draw()
        except BaseException as err:
            self.summary["figures_error"] = f"{type(err).__name__}: {err}"
            self.files = [f for f in self.files if self._made_by_this_run(self.out / f)]  # those drawn
            self.write()
            raise
        if timing_key:
            self.time(timing_key, time.perf_counter() - t0)
        self.finish()
        return made

    def _made_by_this_run(self, path: Path) -> bool:
        """Whether ``path`` exists and was written since this run began (not a previous run's
        figure of the same name)."""
        return path.exists() and path.stat().st_mtime >= self._wall0 - 1.0

    def write(self) -> Path:
        check_writable(self.out, self.name)  # both or neither: a CSV never beside another run's JSON
        self.timing.pop("total_seconds", None)  # always the last key
        self.timing["total_seconds"] = round(time.perf_counter() - self._t0, 3)
        if self.rows:
            keys: List[str] = []
            for r in self.rows:
                keys += [k for k in r if k not in keys]
            with replacing(self.out / f"{self.name}.csv", newline="") as fh:
                w = csv.DictWriter(fh, fieldnames=keys)
                w.writeheader()
                for r in self.rows:
                    w.writerow({k: _plain(v) for k, v in r.items()})
        doc = {
            "experiment": self.name,
            "status": self.status,
            "package_version": tglean_rs.__version__,
            "package_build": tglean_rs.__build__,
            "python": platform.python_version(),
            "machine": platform.machine(),
            "cpus": os.cpu_count(),
            "workers": workers(),
            "load_average_at_end": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
            "written_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "config": _plain(self.config),
            "timing": self.timing,
            "summary": _plain(self.summary),
            "files": sorted(set(self.files + [f"{self.name}.csv"] if self.rows else self.files)),
        }
        path = self.out / f"{self.name}.json"
        with replacing(path) as fh:
            fh.write(json.dumps(doc, indent=2))
        return path


def check_writable(out: Path, name: str) -> None:
    """A PermissionError (or, for a device, pipe or socket there, an OSError) when ``name``'s
    results (``.csv``, ``.json``) in ``out`` could not be replaced. :class:`Results` checks it when made and at every write; a run that prepares
    long before it makes its Results (Experiment 2 builds its teaching data) checks it first."""
    for suffix in (".csv", ".json"):
        check_replaceable(Path(out) / f"{name}{suffix}")


def check_replaceable(path: Path) -> Optional[int]:
    """The mode of the file at ``path`` that a write is to replace (None: no file there); a
    PermissionError when it is read-only or this user cannot write it, an OSError when it is no
    regular file (a device such as /dev/null, a pipe, a socket or a directory, which the rename
    would replace or fail on), as ``Network.save``."""
    path = Path(os.path.realpath(path))
    if not path.exists():
        return None
    st = path.stat()
    if not stat.S_ISREG(st.st_mode):
        raise OSError(errno.EINVAL, "not a regular file (a device, pipe, socket or directory): not replaced",
                      str(path))
    mode = st.st_mode & 0o7777
    if not mode & 0o222 or not os.access(path, os.W_OK):
        raise PermissionError(f"{path}: a read-only file: not replaced")
    return mode


@contextmanager
def replacing(path: Path, newline: Optional[str] = None, binary: bool = False) -> Iterator[IO[Any]]:
    """A text file (``binary``: a binary one) that replaces ``path`` once written whole: an
    interrupted write (Ctrl-C, a full disk) leaves the previous file, not half of a new one.
    As ``Network.save``: a symbolic link is written through, a read-only file (or one this
    user cannot write) is refused with a PermissionError, and the replaced file keeps its mode."""
    path = Path(os.path.realpath(path))
    kept = check_replaceable(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    made = False
    try:
        # a new file (not one planted at the name); a replaced file's mode before any byte, a
        # new one's from the umask
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        made = True
        if kept is not None:
            os.fchmod(fd, kept)
        with (open(fd, "wb") if binary else open(fd, "w", newline=newline)) as fh:
            yield fh
        os.replace(tmp, path)
        made = False
    finally:
        if made:
            tmp.unlink()


def _plain(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, np.ndarray):
        return _plain(v.tolist())
    if isinstance(v, (np.floating,)):
        return float(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, Path):
        return str(v)
    if isinstance(v, float) and not np.isfinite(v):
        return None
    return v


# ---------------------------------------------------------------------------------- metrics

def reach_nrmsd(final_positions: np.ndarray, goal_xs: Sequence[float]) -> float:
    """RMS over trials of the final-position error to (gx, 0.9), divided by the goal range 0.6."""
    p = np.asarray(final_positions, dtype=np.float64).reshape(-1, 2)
    g = np.column_stack([np.asarray(goal_xs, dtype=np.float64), np.full(len(p), GOAL_Y)])
    return float(np.sqrt(np.mean(np.sum((p - g) ** 2, axis=1))) / GOAL_RANGE)


def reach_errors(final_positions: np.ndarray, goal_xs: Sequence[float]) -> np.ndarray:
    p = np.asarray(final_positions, dtype=np.float64).reshape(-1, 2)
    g = np.column_stack([np.asarray(goal_xs, dtype=np.float64), np.full(len(p), GOAL_Y)])
    return np.linalg.norm(p - g, axis=1)


def dataset_ranges(data: np.ndarray) -> np.ndarray:
    """Range (max - min) of each exteroception dim (bearing, distance) over the whole dataset."""
    ext = np.asarray(data)[..., :2].reshape(-1, 2)
    return ext.max(axis=0) - ext.min(axis=0)


def cycle_nrmsd(positions: np.ndarray, teacher: np.ndarray, ranges: np.ndarray) -> float:
    """RMS over the teaching sequence's steps and the two exteroception dims of the executed
    minus the teaching trajectory, each dim divided by its dataset range. ``positions`` are the
    executed positions (>= len(teacher) rows: the start, then one per move)."""
    teacher = np.asarray(teacher)
    n = len(teacher)
    obs = mobile2d.to_polar(np.asarray(positions)[:n])
    if len(obs) < n:  # a shorter run is padded with its last position (the agent stayed)
        obs = np.vstack([obs, np.repeat(obs[-1:], n - len(obs), axis=0)])
    d = (obs - teacher[:, :2]) / ranges
    return float(np.sqrt(np.mean(d ** 2)))


def untrained_goals(n: int, seed: int, trained: Optional[np.ndarray] = None, lo: float = 0.2,
                    hi: float = 0.8, min_gap: float = 0.002) -> np.ndarray:
    """``n`` goal x drawn uniformly from [lo, hi] (seeded), redrawn when within ``min_gap`` of a
    trained goal (so every test goal is untrained)."""
    rng = np.random.default_rng(seed)
    trained = np.arange(25) * 0.025 + 0.2 if trained is None else np.asarray(trained)
    out: List[float] = []
    while len(out) < n:
        g = float(rng.uniform(lo, hi))
        if np.min(np.abs(trained - g)) >= min_gap:
            out.append(g)
    return np.array(out)


def trained_goal_xs(data: np.ndarray) -> np.ndarray:
    d = np.asarray(data)
    reach = d[:, 0, 3] == REACH
    return d[reach, 0, 2]


# -------------------------------------------------------------------------------- networks

#: Names of the shipped networks a user may give where a checkpoint is asked for.
SHIPPED_NAMES = {"1b": "exp1b", "exp1b": "exp1b", "1a": "exp1a", "exp1a": "exp1a", "exp2": "exp2"}


def load_network_2d(spec) -> Network:
    """:func:`load_network` for Experiment 1: a ValueError naming ``spec`` when it is not one of
    the 2D agent's 5-dim networks (the humanoid's is Experiment 2's)."""
    net = load_network(spec)
    if net.config.dims != 5:
        raise ValueError(f"network {spec}: {net.config.dims} dims; Experiment 1 needs the 2D agent's 5 "
                         "(bearing, distance, goal x, category, marker); exp2a / exp2b take the humanoid's")
    return net


def load_network(spec) -> Network:
    """A network given by the user: a shipped name (``1b``/``exp1b``, ``1a``/``exp1a``,
    ``exp2``), a ``.tgl`` file (``Network.load``) or a directory of the authors' library
    (``Network.from_libpvrnn``: its ``parameters/`` or the run directory holding it). A path
    wins over a name when both exist."""
    if isinstance(spec, Network):
        return spec
    if str(spec) == "":
        raise ValueError("network: an empty name (give a .tgl checkpoint, a directory of the authors' "
                         "library, or a shipped name)")
    path = Path(spec)
    if str(spec) in SHIPPED_NAMES and not path.exists():
        return shipped.shipped_network(SHIPPED_NAMES[str(spec)])
    if not path.exists():
        raise FileNotFoundError(f"network {path}: no such file or directory (give a .tgl checkpoint, a "
                                f"directory of the authors' library, or a shipped name: "
                                f"{', '.join(SHIPPED_NAMES)})")
    return Network.from_libpvrnn(path) if path.is_dir() else Network.load(path)


#: A shipped network by name (:func:`tglean_rs.shipped.shipped_network`).
load_shipped = shipped.shipped_network


def train_one(dataset: str, seed: int, epochs: int, path: Optional[Path] = None,
              log: Optional[Callable[[str], None]] = None) -> Dict[str, Any]:
    """Trains one Experiment 1 network on a named dataset; saves it to ``path`` when given."""
    data = mobile2d.dataset(dataset)
    net = Network(NetworkConfig.experiment1(), seed=seed)
    t0 = time.perf_counter()
    curve = net.train(data, epochs=epochs)
    dt = time.perf_counter() - t0
    if path is not None:
        output_dir(Path(path).parent)
        net.save(Path(path))
    rec = float(curve["rec_err"][-1]) if len(curve["rec_err"]) else float("nan")
    if log:
        log(f"  trained {dataset} seed {seed}: {epochs} epochs in {dt:.1f} s, rec_err {rec:.3e}")
    return {"dataset": dataset, "seed": seed, "epochs": epochs, "seconds": dt, "rec_err": rec,
            "network": net, "path": str(path) if path else None}


def parallel(fn: Callable[..., Any], jobs: Iterable[tuple], n: Optional[int] = None) -> List[Any]:
    """Runs ``fn(*job)`` for every job over ``n`` threads (the core releases the GIL in
    training and planning, so threads use the cores); results in job order. Ctrl-C ends the
    running jobs' training, planning and inference calls within about 0.1 s (and makes their
    next calls raise), drops the queued jobs, and raises KeyboardInterrupt once no job runs."""
    jobs = list(jobs)
    n = n or workers()
    if n <= 1 or len(jobs) <= 1:
        return [fn(*j) for j in jobs]
    ex = ThreadPoolExecutor(max_workers=n)
    asked = False
    try:
        futs = [ex.submit(fn, *j) for j in jobs]
        return [f.result() for f in futs]
    except KeyboardInterrupt:
        # Worker threads get no signals: ask their running calls to end, drop the queued ones.
        asked = True
        _core._request_stop(True)
        raise
    finally:
        while True:  # a second Ctrl-C while the workers finish must not cut the wait short
            try:
                ex.shutdown(wait=True, cancel_futures=asked)
                break
            except KeyboardInterrupt:
                asked = True
                _core._request_stop(True)
        if asked:
            _core._request_stop(False)  # only once no job of ours runs


def cached_path(dataset: str, seed: int, epochs: int, cache: Optional[Path]) -> Optional[Path]:
    """Where :func:`get_network` keeps that network: ``cache/<dataset>_seed<seed>_e<epochs>.tgl``."""
    return None if cache is None else Path(cache) / f"{dataset}_seed{seed}_e{epochs}.tgl"


def network_source(dataset: str, seed: int, epochs: int, cache: Optional[Path]) -> str:
    """What :func:`get_network` is about to do for that network, for the results' config: load
    it from the cache or train it (and save it there). Asked before it runs."""
    path = cached_path(dataset, seed, epochs, cache)
    what = f"{dataset} seed {seed}, {epochs} epochs"
    if path is not None and path.exists():
        return f"{what}: loaded from {path}"
    return f"{what}: trained here" + (f", saved to {path}" if path is not None else "")


def get_network(dataset: str, seed: int, epochs: int, cache: Optional[Path],
                log: Optional[Callable[[str], None]] = None) -> Network:
    """A trained network: loaded from :func:`cached_path` when there (a ValueError when the
    file holds another network than its name says), else trained (and saved there)."""
    path = cached_path(dataset, seed, epochs, cache)
    if path is not None and path.exists():
        net = Network.load(path)
        try:
            held = len(net.latent()[0][0])  # the sequences its posterior holds
        except ValueError:  # no posterior
            held = 0
        want = len(mobile2d.dataset(dataset))
        if (net.epoch, net.seed, held) != (epochs, seed, want):
            raise ValueError(f"cached network {path} is at epoch {net.epoch} with seed {net.seed} and "
                             f"{held} trained sequences, not the {epochs} epochs, seed {seed} and {want} "
                             f"sequences of {dataset} its name says: remove it to train it again")
        if log:
            log(f"  loaded {path}")
        return net
    return train_one(dataset, seed, epochs, path, log)["network"]


# -------------------------------------------------------------------------------- episodes

def drive(planner: Planner, goal: Sequence[float], steps: int, stop: bool = True):
    """The closed loop of :func:`tglean_rs.run_episode` (move 0.025 toward the plan's next
    position, the smoothed one when the planner smooths), recording the calls at which the stop
    rule fired in ``episode.stop_fired``; with ``stop`` the episode ends at the first."""
    fired = []

    def note(step, r):
        if r.stop:
            fired.append(step + 1)

    ep = run_episode(planner, Mobile2D(), goal=goal, max_steps=steps, callback=note, stop=stop)
    ep.stop_fired = fired
    return ep


def reach(net: Network, gx: float, iterations: int = 500, seed: int = 0, max_steps: int = 70,
          smooth: bool = False, **planner_kw: Any):
    """One closed-loop reach to (gx, 0.9); returns the :class:`Episode`. ``smooth``: the
    engine's plan smoothing (``Planner(smooth=True)``, the reference scripts' blend)."""
    planner = Planner(net, iterations=iterations, seed=seed, smooth=smooth, **planner_kw)
    return run_episode(planner, Mobile2D(), goal=(gx, REACH), max_steps=max_steps)


def cycle(net: Network, category: float, iterations: int = 500, seed: int = 0,
          steps: int = 69, smooth: bool = False, **planner_kw: Any):
    """One closed-loop cycling run (``category`` 0 cw, -1 ccw) of ``steps`` moves.

    The cycling protocol executes all ``steps`` moves: a cycling goal has no distal step, so a
    stop-rule firing (a spurious marker peak in an unconverged plan) does not end the run; the
    calls at which it fired are in ``episode.stop_fired``."""
    planner = Planner(net, iterations=iterations, seed=seed, smooth=smooth, **planner_kw)
    return drive(planner, (0.0, category), steps, stop=False)


def log_to_stdout(quiet: bool = False) -> Callable[[str], None]:
    def log(msg: str) -> None:
        if not quiet:
            print(msg, flush=True)
    return log


def strip_optimizer(src: Path, dst: Path) -> int:
    """Copies a checkpoint without its Adam state (the shipped files need only the weights and
    the trained posterior A; training can continue from them with a fresh optimiser). Returns
    the new size in bytes."""
    Network.load(Path(src)).save(Path(dst), optimizer=False)
    return Path(dst).stat().st_size
