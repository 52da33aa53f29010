"""Closed-loop helper for Experiment 2: the planner drives the simulated humanoid online.

Each control step (0.1 s, 10 Hz): observe 14 joint angles + 2 head angles, scale them with the
teaching data's ``lo``/``hi``, run one planning call (``Planner.step``: a fixed number of error
regression iterations), unscale the next row's predicted joints -> 14 motor targets, step the
physics world once. Per step the wall-clock time of the planning call and of the physics step are
measured; the loop reports them against the control period.

Bounding the planning iterations by the control period: ``time_budget`` (seconds) is handed to
every ``Planner.step``, which stops iterating once it is spent (the engine's per-call budget);
:func:`calibrate_iterations` also measures the cost of one iteration on this machine and picks
the largest count (at most the paper's 100) whose planning step plus physics step fits into the
period with a safety margin, so that the budget is a guard, not the rule. With
``realtime=True`` the loop also paces itself to the wall clock (sleeps the rest of each period)
and counts overruns.

Motor target: the teaching data record *measured* joint angles; while holding the object they show
the hands touching it, not squeezing it, and the world's grasp rule needs a commanded squeeze (see
``rust/world/humanoid/grasp.rs``). ``target_offset`` (14 radians, or a callable of the predicted
row) is added to the unscaled prediction; :func:`squeeze_offset_from_data` estimates it from the
teaching data (commanded minus measured, per joint, over the rows where the object is held).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, List, Optional, Sequence, Union

import numpy as np

from tglean_rs.worlds import humanoid as hw

N_SENSORY = 16  # 14 joints + head pan/tilt
SCALED_DIMS = 20  # a row's dims: sensory, goal (3), distal marker; the scaling's lo/hi per dim
GOAL_DIMS = [16, 17, 18]
MARKER_DIM = 19


def goal_vector(goal) -> np.ndarray:
    """The 3-dim goal (g_alpha, place, swing) of a place position in [-1, 1] or ``"swing"``."""
    if goal is None or (isinstance(goal, str) and goal == "swing"):
        return np.array([0.0, 0.0, 1.0])
    return np.array([float(goal), 1.0, 0.0])


SOFTMAX_LIMIT = 1.25
HEAD_DIMS = [14, 15]


def dim_weights(head_weight: float = 1.0, dims: int = SCALED_DIMS):
    """Per-dim reconstruction weights (``Planner(dim_weights=...)``) with the two head angles
    (the only exteroception: where the object is) weighted ``head_weight`` against 1 for the
    14 joints and the goal; None for 1 (the spec's objective)."""
    if head_weight == 1.0:
        return None
    w = [1.0] * dims
    for k in HEAD_DIMS:
        w[k] = float(head_weight)
    return w



def sensory_row(obs: dict, lo: np.ndarray, hi: np.ndarray, clip: bool = True) -> np.ndarray:
    """An observation dict -> the 16 scaled sensory values; with ``clip`` (default) clipped to
    the softmax coding's range [-1.25, 1.25] (the engine rejects values outside it; a robot that
    wanders outside the teaching data's range, e.g. the head turning far, saturates)."""
    raw = np.concatenate([np.asarray(obs["joints"], float), np.asarray(obs["head"], float)])
    row = -1.0 + 2.0 * (raw - lo[:N_SENSORY]) / (hi[:N_SENSORY] - lo[:N_SENSORY])
    return np.clip(row, -SOFTMAX_LIMIT, SOFTMAX_LIMIT) if clip else row


def unscale_joints(pred: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Scaled predicted joints (14) -> radians."""
    return lo[:14] + (np.asarray(pred[:14], float) + 1.0) * 0.5 * (hi[:14] - lo[:14])


def squeeze_offset_from_data(data: dict, rows=(33, 58)) -> np.ndarray:
    """Mean (commanded target at row t-1) - (measured joints at row t) per joint over the rows
    where the teacher holds the object (default rows 33-58, between grasp and putting down),
    grasp-place and grasp-swing trajectories alike: the part of the command that the measured
    angles do not show (squeeze and gravity sag)."""
    raw, tg = np.asarray(data["raw"]), np.asarray(data["targets"])
    a, b = rows
    diff = tg[:, a - 1:b, :] - raw[:, a:b + 1, :14]
    return diff.reshape(-1, 14).mean(0)


@dataclass
class LoopResult:
    """What :func:`run_closed_loop` returns (per control step unless noted)."""

    joints: np.ndarray  # (steps + 1, 14) measured joint angles, radians
    head: np.ndarray  # (steps + 1, 2)
    targets: np.ndarray  # (steps, 14) motor targets sent
    object_position: np.ndarray  # (steps + 1, 3)
    grasped: np.ndarray  # (steps + 1,) bool
    plan_seconds: np.ndarray  # (steps,)
    physics_seconds: np.ndarray  # (steps,)
    distal_step: List[Optional[float]] = field(default_factory=list)
    expected_goal: np.ndarray = None  # (steps, 3) at the current row
    free_energy: np.ndarray = None  # (steps,)
    evidence_fe: np.ndarray = None
    expected_fe: np.ndarray = None
    plans: Optional[np.ndarray] = None  # (steps, W, dims) if keep_plans
    stopped_at: Optional[int] = None  # step at which the stop rule first fired
    overruns: int = 0  # steps whose planning + physics exceeded the period
    clipped_steps: int = 0  # steps whose observation was clipped to the softmax range
    period: float = hw.CONTROL_PERIOD
    grasp_events: list = field(default_factory=list)

    @property
    def step_seconds(self) -> np.ndarray:
        return self.plan_seconds + self.physics_seconds

    def timing(self) -> dict:
        p, s, t = self.plan_seconds, self.physics_seconds, self.step_seconds
        return {
            "period_s": self.period,
            "plan_mean_s": float(p.mean()), "plan_max_s": float(p.max()),
            "plan_p95_s": float(np.percentile(p, 95)),
            "physics_mean_s": float(s.mean()), "physics_max_s": float(s.max()),
            "step_mean_s": float(t.mean()), "step_max_s": float(t.max()),
            "fraction_within_period": float((t < self.period).mean()),
            "overruns": int(self.overruns), "steps": int(len(p)),
            "clipped_steps": int(self.clipped_steps),
        }


def run_closed_loop(
    planner,
    world: "hw.Humanoid",
    goal,
    lo: np.ndarray,
    hi: np.ndarray,
    steps: int = 99,
    target_offset: Union[None, np.ndarray, Callable[[np.ndarray], np.ndarray]] = None,
    hold_offset: Optional[np.ndarray] = None,
    stop_on_distal: bool = False,
    settle_steps: int = 10,
    realtime: bool = False,
    keep_plans: bool = False,
    callback: Optional[Callable] = None,
    frames: Optional[list] = None,
    time_budget: Optional[float] = None,
) -> LoopResult:
    """Runs ``planner`` (a :class:`tglean_rs.Planner` for the Experiment 2 network) against
    ``world`` (already reset to its object position and goal) for ``steps`` control steps.

    ``goal``: a place position in [-1, 1] or ``"swing"`` (or a 3-vector). With ``stop_on_distal``
    ``hold_offset`` (14 radians) is added on top while the world reports the object grasped: a
    controller-side squeeze that keeps a formed grasp from opening by the prediction's
    errors (off by default; see docs/results-exp2.md). With ``stop_on_distal``
    the loop ends when the stop rule fires; either way, ``settle_steps`` more physics steps
    follow with the last targets held (so a released object comes to rest; not timed).
    ``callback(step, result, obs)`` may return False to stop. ``frames``: pass a list to collect
    (``world.link_poses()``, observation) of the start and of every step, for rendering (see
    :class:`Snapshot`).
    """
    g = np.asarray(goal, float) if np.ndim(goal) == 1 else goal_vector(goal)
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    planner.reset()
    obs = world.observe()
    tr = _Trace(frames)
    tr.observe(world, obs)
    t_next = time.perf_counter()
    for k in range(steps):
        row = sensory_row(obs, lo, hi)
        tr.clipped += int(np.any(np.abs(sensory_row(obs, lo, hi, clip=False)) > SOFTMAX_LIMIT))
        t0 = time.perf_counter()
        r = planner.step(row, g) if time_budget is None else planner.step(row, g, time_budget=time_budget)
        t1 = time.perf_counter()
        tr.call(r, keep_plans)
        if r.stop and tr.stopped_at is None:
            tr.stopped_at = k
        if callback is not None and callback(k, r, obs) is False:
            break
        if r.next_sensory is None or (stop_on_distal and r.stop):
            tr.tp.append(t1 - t0)
            tr.ts.append(0.0)
            break
        tgt = _motor_target(r, obs, (lo, hi), target_offset, hold_offset)
        t2 = time.perf_counter()
        obs = world.step(tgt)
        t3 = time.perf_counter()
        tr.tp.append(t1 - t0)
        tr.ts.append(t3 - t2)
        tr.overruns += int((t1 - t0) + (t3 - t2) > world.control_period)
        tr.T.append(tgt)
        tr.observe(world, obs)
        if realtime:
            t_next += world.control_period
            rest = t_next - time.perf_counter()
            if rest > 0:
                time.sleep(rest)
            else:
                t_next = time.perf_counter()
    last = tr.T[-1] if tr.T else np.asarray(obs["joints"])
    for _ in range(settle_steps):
        tr.observe(world, world.step(last))
    return tr.result(world, keep_plans)


def _motor_target(r, obs: dict, scaling, target_offset, hold_offset) -> np.ndarray:
    """The next joint targets: the plan's next row unscaled, plus the squeeze offset (an array or
    a function of the targets), plus ``hold_offset`` while the object is grasped."""
    tgt = unscale_joints(np.asarray(r.next_sensory), *scaling)
    if target_offset is not None:
        tgt = tgt + (target_offset(tgt) if callable(target_offset) else np.asarray(target_offset))
    if hold_offset is not None and obs["grasped"]:
        tgt = tgt + np.asarray(hold_offset)
    return tgt


class _Trace:
    """What :func:`run_closed_loop` records: every observation (and with ``frames`` the link
    poses), every call's readings, the targets sent and the step times."""

    def __init__(self, frames: Optional[list]):
        self.frames = frames
        self.J, self.H, self.O, self.G, self.T = [], [], [], [], []
        self.tp, self.ts, self.ds, self.eg, self.fe, self.efe, self.xfe, self.plans = [], [], [], [], [], [], [], []
        self.stopped_at, self.overruns, self.clipped = None, 0, 0

    def observe(self, world, obs: dict) -> None:
        self.J.append(obs["joints"])
        self.H.append(obs["head"])
        self.O.append(obs["object_position"])
        self.G.append(obs["grasped"])
        if self.frames is not None:
            self.frames.append((world.link_poses().copy(), obs))

    def call(self, r, keep_plans: bool) -> None:
        self.ds.append(r.distal_step)
        self.eg.append(np.asarray(r.expected_goal)[max(0, r.past - 1)])
        self.fe.append(r.free_energy)
        self.efe.append(r.evidence_fe)
        self.xfe.append(r.expected_fe)
        if keep_plans:
            self.plans.append(np.asarray(r.plan))

    def result(self, world, keep_plans: bool) -> "LoopResult":
        return LoopResult(
            joints=np.array(self.J), head=np.array(self.H), targets=np.array(self.T),
            object_position=np.array(self.O), grasped=np.array(self.G, bool), plan_seconds=np.array(self.tp),
            physics_seconds=np.array(self.ts), distal_step=self.ds, expected_goal=np.array(self.eg),
            free_energy=np.array(self.fe), evidence_fe=np.array(self.efe), expected_fe=np.array(self.xfe),
            plans=np.stack(self.plans) if keep_plans and self.plans else None, stopped_at=self.stopped_at,
            overruns=self.overruns, clipped_steps=self.clipped, period=world.control_period,
            grasp_events=list(world.grasp_events()),
        )


def calibrate_iterations(network, world_factory: Callable[[], "hw.Humanoid"], lo, hi,
                         max_iterations: int = 100, window: int = 100, margin: float = 0.8,
                         probe_steps: int = 8, goal=0.0, **planner_kw) -> dict:
    """Chooses the planning iterations per step so that planning + physics fit in
    ``margin`` x the control period: probes ``probe_steps`` steps (past 1..probe_steps, i.e. the
    full-length forward/backward over the window) with ``max_iterations``, measures seconds per
    iteration (the window cost is the same at every step) and the physics step, and returns
    ``{"iterations", "seconds_per_iteration", "physics_s", "budget_s"}``."""
    import tglean_rs

    pl = tglean_rs.Planner(network, window=window, iterations=max_iterations, lr=0.1,
                           sensory_dims=list(range(N_SENSORY)), goal_dims=GOAL_DIMS,
                           marker_dim=MARKER_DIM, **planner_kw)
    w = world_factory()
    res = run_closed_loop(pl, w, goal, lo, hi, steps=probe_steps, settle_steps=0)
    per_it = float(np.median(res.plan_seconds)) / max_iterations
    phys = float(np.median(res.physics_seconds))
    budget = margin * w.control_period - phys
    its = int(max(1, min(max_iterations, budget // per_it))) if per_it > 0 else max_iterations
    return {"iterations": its, "seconds_per_iteration": per_it, "physics_s": phys,
            "budget_s": budget, "margin": margin}


# ---------------------------------------------------------------- shared by exp2a / exp2b

from tglean_rs.shipped import DATA_DIR, SHIPPED  # noqa: E402 (kept beside their users)

SHIPPED_NET = str(SHIPPED["exp2"])
SHIPPED_SCALING = str(DATA_DIR / "exp2_scaling.json")


def is_shipped(network) -> bool:
    """Whether ``network`` names the shipped Experiment 2 network: None, or the name ``exp2``
    (when no such file is in the way)."""
    import os

    from tglean_rs.experiments.common import SHIPPED_NAMES

    named = isinstance(network, str) and SHIPPED_NAMES.get(network) == "exp2" and not os.path.exists(network)
    if network is None or named:
        return True
    try:  # the shipped file itself, by any path to it
        return isinstance(network, (str, os.PathLike)) and os.path.samefile(network, SHIPPED_NET)
    except OSError:
        return False


def load_network(network=None):
    """(network, what to record): ``network`` itself when it is a Network (None recorded); the
    shipped Experiment 2 network for None or ``"exp2"``; else what
    :func:`tglean_rs.experiments.common.load_network` takes (a ``.tgl`` path, str or Path)."""
    import tglean_rs
    from tglean_rs.experiments import common

    if isinstance(network, tglean_rs.Network):
        net, name = network, None
    elif is_shipped(network):
        return common.load_shipped("exp2"), SHIPPED_NET
    else:
        net, name = common.load_network(network), str(network)
    if net.config.dims != SCALED_DIMS:
        raise ValueError(f"network {name or 'given'}: {net.config.dims} dims; Experiment 2 needs the "
                         f"humanoid's {SCALED_DIMS} (14 joints, 2 head angles, the 3-dim goal, the marker)")
    return net, name


def load_scaling(path: Optional[str] = None) -> dict:
    """``lo``/``hi`` (20) of the teaching data's scaling and the per-dim data range (``min``,
    ``max`` of the raw teaching data), as written by ``scripts/train_exp2.py`` next to the
    shipped network."""
    import json

    path = path or SHIPPED_SCALING
    with open(path) as f:
        try:
            s = json.load(f)
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise ValueError(f"scaling file {path}: not JSON ({err})") from None
    if not isinstance(s, dict):
        raise ValueError(f"scaling file {path}: want an object with 'lo' and 'hi', got {type(s).__name__}")
    out = {k: np.asarray(v, float) if isinstance(v, list) else v for k, v in s.items()}
    for k in ("lo", "hi"):
        v = out.get(k)
        if not isinstance(v, np.ndarray) or v.shape != (SCALED_DIMS,) or not np.all(np.isfinite(v)):
            raise ValueError(f"scaling file {path}: '{k}' must be a list of {SCALED_DIMS} finite numbers, "
                             f"got {s.get(k)!r:.80}")
    if not np.all(out["hi"] > out["lo"]):
        k = int(np.argmax(~(out["hi"] > out["lo"])))
        raise ValueError(f"scaling file {path}: hi[{k}] = {out['hi'][k]} must be above lo[{k}] = {out['lo'][k]}")
    return out


def scaling_for(network=None, path: Optional[str] = None) -> Optional[dict]:
    """The scaling that belongs with ``network``: the file at ``path`` if given; the shipped
    scaling for the shipped network (``network`` None or ``"exp2"``); else ``scaling.json`` next to the
    checkpoint (``scripts/train_exp2.py`` writes it beside ``net.tgl``) if it exists; else None
    (the caller falls back to its teaching data's ``lo``/``hi``). A network sees its inputs
    through the scaling it was trained with, so evaluating it with another one shifts every
    observation."""
    import os

    if path:
        return load_scaling(path)
    if is_shipped(network):
        return load_scaling(SHIPPED_SCALING)
    if isinstance(network, (str, os.PathLike)):
        p = os.path.join(os.path.dirname(os.path.abspath(network)), "scaling.json")
        if os.path.exists(p):
            return load_scaling(p)
    return None


def teaching_data(path: Optional[str] = None, seed: int = 0) -> dict:
    """The teaching data: ``results/exp2/dataset.npz`` (relative to the current directory)
    written by the training script if it exists (or ``path``), else regenerated (deterministic
    from ``seed``; about 1-2 minutes). Its ``source`` says which (the runs record it)."""
    import os

    p = path or os.path.join("results", "exp2", "dataset.npz")
    if os.path.exists(p):
        d = dict(np.load(p))
        d["goal"] = [None if np.isnan(g) else float(g) for g in d["goal"]]
        d["source"] = os.path.abspath(p)
        return d
    d = hw.dataset(seed=seed)
    d["source"] = f"regenerated (seed {seed})"
    return d


def data_source(data: dict) -> str:
    """Where a teaching set came from, for the results' config: its file, ``regenerated (seed
    S)``, or ``given`` for one passed in without a record."""
    return str(data.get("source", "given"))


class Snapshot:
    """A recorded world state that :func:`tglean_rs.worlds.humanoid.draw` can render."""

    def __init__(self, poses, obs, goal):
        self._poses, self._obs, self.goal = poses, obs, goal

    def observe(self):
        return self._obs

    def link_poses(self):
        return self._poses


def results(out_dir: str, name: str, config: dict, started: float):
    """The Results of a run (``tglean_rs.experiments.common.Results``, Experiment 1's layout:
    ``name.csv`` with one row per trial, ``name.json`` with the package version and build, the
    machine, ``config``, ``timing`` from ``started`` (a ``time.perf_counter()``), ``summary``
    and ``files``), its JSON written at once with status incomplete: made at the run's start,
    :func:`fill`-ed at its end, then :func:`write_with_figure` or its ``finish()``."""
    from pathlib import Path

    from tglean_rs.experiments.common import Results

    return Results(Path(out_dir), name, config, started=started)


def fill(res, rows: List[dict], summary: dict, files: Sequence[str] = ()) -> None:
    """Puts a finished run's trial rows, summary and files into ``res`` (made by
    :func:`results` at the run's start)."""
    from pathlib import Path

    for r in rows:
        res.add(**r)
    res.summary = dict(summary)
    for f in files:
        res.file(Path(f))


def write_with_figure(res, draw: Callable[[str], None], filename: str) -> None:
    """Writes ``res``, then draws ``draw(path)`` into ``filename`` beside it and finishes it
    with the figure. A figure that fails is recorded in the JSON as ``figures_error`` and
    printed, and the run goes on (the numbers are in the tables); an error writing the tables
    is the run's, and goes on."""
    res.write()
    try:
        draw(str(res.out / filename))
        res.file(res.out / filename)
    except Exception as e:  # a figure is a convenience
        res.summary["figures_error"] = f"{type(e).__name__}: {e}"
        print(f"(no figure: {e})")
    res.finish()
