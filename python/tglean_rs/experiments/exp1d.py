"""Experiment 1D (paper Sec. 4.1.4, eq. 14, Fig. 17): travel-time minimisation makes the
ill-posed planning of dataset ``ar`` well-posed.

``networks`` networks trained on ``ar`` (25 reaches, short and long paths alternating); 4
untrained test goals away from the edges and the centre; for each goal ``samples`` plans from
the start (one planning call of ``iterations`` iterations, samples batched in the call, in
``chunks`` calls with different noise seeds), without TTM and with TTM (k = 0.1). A plan is
"short" when its route passes the obstacle on the goal's side: the decoded position at the first
plan row with y >= 0.5 (the obstacle's height) lies on the goal's side of x = 0.5. Plans whose
path (the polyline of their decoded positions) enters the obstacle pass it on no side: they are
"through"; plans that never get to y = 0.5 are "none". Both count as not short.
``p_short_side_rule`` gives P(short) by the side alone (through plans too, as before session 18),
for comparison with figures made that way.

Plan selection: the planner returns the best of its B samples by free energy (F_plan, F'_plan
with TTM). ``p_short_best_of_B`` is P(short) for that selected plan, estimated from the same
samples without further planning: the probability that the lowest-free-energy sample of a random
B-subset is short, averaged over all B-subsets (a U-statistic; its expectation is P(short) of the
best of B fresh independent samples). B = 1 is ``p_short``. ``SELECT_B`` = 8, the sample count ``tglean exp1c``
uses, gets its own figure; every B in ``BEST_OF`` is in the CSV and JSON.

Where a plan puts its arrival: ``marker_ahead_short`` / ``marker_ahead_long`` is the share of the
cell's short / long plans that reach the goal (within ``ARRIVAL_RADIUS``) whose decoded distal
marker peaks ``AHEAD_ROWS`` or more rows before that arrival: a plan that lowers TTM's gamma by
moving the marker rather than by arriving sooner (docs/results-exp1.md, 1D, session 20).

Writes exp1d.csv (per network, goal, condition), exp1d.json, fig17_short_path.png,
fig17_short_path_best_of_8.png and fig15_samples_<cond>.png.
"""

from __future__ import annotations

import time
from fractions import Fraction
from math import comb
from pathlib import Path
from typing import Any, Dict, Optional, Sequence, Tuple

import numpy as np

from tglean_rs import Planner
from tglean_rs.experiments import common
from tglean_rs.experiments.common import REACH, Results
from tglean_rs.worlds import Mobile2D, mobile2d

GOALS = (0.3125, 0.4125, 0.5875, 0.6875)
TTM_K = 0.1
#: Sample counts B whose best-of-B P(short) is reported, and the headline one.
BEST_OF = (1, 2, 4, 8, 16, 32)
SELECT_B = 8
#: ``prior_init``: start each plan's posterior on a path of the network's prior
#: (``Planner(prior_init=True)``) instead of A = 0, the spec's (the default).
FULL = dict(epochs=100000, networks=3, samples=1000, chunks=4, iterations=500, prior_init=False)
QUICK = dict(epochs=300, networks=1, samples=16, chunks=2, iterations=40, prior_init=False)
#: A plan "arrives" at its first row within this distance of (goal x, 0.9); its marker is
#: "ahead" when it peaks at least ``AHEAD_ROWS`` rows before that.
ARRIVAL_RADIUS = 0.03
AHEAD_ROWS = 5


def enters_box(xy: np.ndarray, box=mobile2d.OBSTACLE) -> bool:
    """Whether the polyline through the points ``xy`` (n, 2) enters the open box (x_min, y_min,
    width, height): Liang-Barsky clipping of every segment (touching the surface is not
    entering)."""
    x0, y0, w, h = box
    p, d = xy[:-1], np.diff(xy, axis=0)
    t0, t1 = np.zeros(len(d)), np.ones(len(d))
    for k, lo, hi in ((0, x0, x0 + w), (1, y0, y0 + h)):
        pk, dk = p[:, k], d[:, k]
        with np.errstate(divide="ignore", invalid="ignore"):
            ta, tb = (lo - pk) / dk, (hi - pk) / dk
        still = dk == 0  # parallel to this slab: inside it throughout or never
        inside = (pk > lo) & (pk < hi)
        t0 = np.maximum(t0, np.where(still, np.where(inside, -np.inf, np.inf), np.minimum(ta, tb)))
        t1 = np.minimum(t1, np.where(still, np.where(inside, np.inf, -np.inf), np.maximum(ta, tb)))
    return bool(np.any(t0 < t1))


def positions(plan: np.ndarray) -> np.ndarray:
    """A plan's decoded positions (W, 2), from its (bearing, distance) rows."""
    return mobile2d.from_polar(np.asarray(plan)[:, :2])


def route(plan: np.ndarray, xy: Optional[np.ndarray] = None) -> Tuple[str, bool]:
    """(side, through) of a plan: 'left' / 'right' of x = 0.5 where it first reaches y >= 0.5
    ('none' when it never does), and whether its path enters the obstacle. ``xy``: its
    :func:`positions`, when already at hand."""
    xy = positions(plan) if xy is None else xy
    idx = np.nonzero(xy[:, 1] >= 0.5)[0]
    side = "none" if len(idx) == 0 else ("left" if xy[idx[0], 0] < 0.5 else "right")
    return side, enters_box(xy)


def labels(routes: Sequence[Tuple[str, bool]], gx: float, through: bool = True) -> np.ndarray:
    """'short' / 'long' / 'through' / 'none' per :func:`route` for a goal at ``gx``;
    ``through=False``: by the side alone, never 'through'."""
    goal_side = "left" if gx < 0.5 else "right"
    out = []
    for side, inside in routes:
        if through and inside:
            out.append("through")
        else:
            out.append(side if side == "none" else ("short" if side == goal_side else "long"))
    return np.array(out)


def classify(plans: np.ndarray, gx: float, through: bool = True) -> np.ndarray:
    """:func:`labels` of every plan (samples, W, dims)."""
    return labels([route(p) for p in plans], gx, through)


def marker_lead(plan: np.ndarray, gx: float, xy: Optional[np.ndarray] = None) -> Optional[int]:
    """Rows from the decoded distal marker's peak (over rows 1.., as the distal softmax) to the
    plan's arrival, its first row within ``ARRIVAL_RADIUS`` of (gx, 0.9); None when the plan
    never arrives. Positive: the marker comes first. ``xy`` as for :func:`route`."""
    plan = np.asarray(plan)
    xy = positions(plan) if xy is None else xy
    d = np.hypot(*(xy - (gx, common.GOAL_Y)).T)
    if not np.any(d < ARRIVAL_RADIUS):
        return None
    return int(np.argmax(d < ARRIVAL_RADIUS)) - (int(np.argmax(plan[1:, mobile2d.MARKER])) + 1)


def share_ahead(leads: Sequence[Optional[int]], cls: np.ndarray, label: str) -> Optional[float]:
    """The share of the ``label`` plans that arrive whose marker is ``AHEAD_ROWS`` or more ahead."""
    v = [lead for lead, c in zip(leads, cls) if c == label and lead is not None]
    return float(np.mean([lead >= AHEAD_ROWS for lead in v])) if v else None


def best_of_probability(short: np.ndarray, fe: np.ndarray, b: int) -> float:
    """P(the lowest-``fe`` sample of a random ``b``-subset of the samples is short), exactly:
    sample i (rank i by ascending free energy, 0-based) is a subset's best iff the other b - 1
    members all rank after it, C(n - 1 - i, b - 1) of the C(n, b) subsets."""
    short, fe = np.asarray(short, dtype=bool), np.asarray(fe, dtype=np.float64)
    n = len(fe)
    if short.shape != fe.shape or not 1 <= b <= n:
        raise ValueError(f"best_of_probability: {n} samples, {short.size} labels, b = {b}")
    order = np.argsort(fe, kind="stable")
    weights = [comb(n - 1 - i, b - 1) for i in range(n)]
    hits = sum(w for w, s in zip(weights, short[order]) if s)
    return float(Fraction(hits, comb(n, b)))


def run(out: Path, quick: bool = False, cache: Optional[Path] = None, quiet: bool = False,
        goals=GOALS, network: Optional[Sequence[str]] = None, **overrides: Any) -> Dict[str, Any]:
    """Runs Experiment 1D; returns the summary dict. ``network``: checkpoints (``.tgl`` files or
    directories of the authors' library) to run the protocol on instead of training
    ``networks`` networks on ``ar`` (their index takes the place of the seed in the tables)."""
    log = common.log_to_stdout(quiet)
    p = dict(QUICK if quick else FULL)
    p.update({k: v for k, v in overrides.items() if v is not None})
    out = Path(out)
    cache = Path(cache) if cache else out / "networks"
    given = [str(n) for n in network] if network else None
    if given:  # nothing is trained: the config records what was run
        p.update(networks=len(given), epochs=None)
    seeds = list(range(len(given) if given else p["networks"]))
    loaded = [common.load_network_2d(n) for n in given] if given else None  # checked before the results begin
    res = Results(out, "exp1d", dict(p, goals=list(goals), ttm_k=TTM_K, seeds=seeds, quick=quick,
                                     dataset="given checkpoints" if given else "ar", networks_given=given))
    t0 = time.perf_counter()
    res.config["calls_per_cell"] = calls_per_cell(p)
    if not given:
        res.config["network_sources"] = [common.network_source("ar", s, p["epochs"], cache) for s in seeds]
    nets = _networks(p, given, loaded, seeds, cache, log)
    res.time("training_seconds", time.perf_counter() - t0)
    t1 = time.perf_counter()
    agg = _plan_cells(nets, p, goals)
    res.time("planning_seconds", time.perf_counter() - t1)
    P, PB = _tables(agg, res, seeds, given, len(goals), log)
    res.write_with_figures(lambda: _figures(res, out, goals, P, PB, agg))
    return res.summary


def _networks(p: Dict[str, Any], given, loaded, seeds, cache: Path, log) -> list:
    """The given checkpoints (``loaded``), or ``p["networks"]`` networks trained on ``ar`` (cached)."""
    if given:
        log(f"1D: {len(given)} given networks (nothing trained; --epochs and --cache unused): {', '.join(given)}")
        return loaded
    log(f"1D: {len(seeds)} networks on ar, {p['epochs']} epochs")
    return common.parallel(common.get_network, [("ar", s, p["epochs"], cache, log) for s in seeds])


def calls_per_cell(p: Dict[str, Any]) -> int:
    """The planning calls of a cell: ``p["chunks"]``, fewer when there are fewer samples (each
    call plans at least one)."""
    return min(p["chunks"], p["samples"])


def _plan_cells(nets: list, p: Dict[str, Any], goals) -> Dict[tuple, Dict[str, Any]]:
    """Every (network, goal, condition) cell's samples: ``p["chunks"]`` planning calls (at most
    ``samples``) of ``samples / chunks`` batched samples from the start (the remainder spread
    over the first calls), each with its own seed. Returns per
    cell the labels (all, and of the first 40 plans kept for the figure), the plans kept, the
    free energies, the planning seconds, the goal x, the side rule's P(short) per call and every
    plan's :func:`marker_lead`."""
    start = np.asarray(Mobile2D().observe(), dtype=np.float64)
    chunks = calls_per_cell(p)

    def per(chunk: int) -> int:
        """The samples of call ``chunk``: ``samples`` split as equally as they go."""
        return p["samples"] // chunks + (chunk < p["samples"] % chunks)

    def one(ni: int, gi: int, g: float, ttm: float, chunk: int):
        ts = time.perf_counter()
        pl = Planner(nets[ni], iterations=p["iterations"], samples=per(chunk), ttm=ttm, prior_init=p["prior_init"],
                     seed=10_000 * ni + 1000 * gi + 10 * chunk + (1 if ttm else 0))
        r = pl.step(start, (g, REACH))
        plans = np.asarray(r.plans)
        xys = [positions(p) for p in plans]  # once, for the routes and the marker leads
        routes = [route(p, xy) for p, xy in zip(plans, xys)]  # once, for both rules
        side_short = float(np.mean(labels(routes, g, through=False) == "short"))
        leads = [marker_lead(p, g, xy) for p, xy in zip(plans, xys)]
        return ni, gi, g, ttm, chunk, labels(routes, g), plans[:40], np.asarray(r.free_energies), \
            time.perf_counter() - ts, side_short, leads

    jobs = [(ni, gi, float(g), ttm, c) for ni in range(len(nets)) for gi, g in enumerate(goals)
            for ttm in (0.0, TTM_K) for c in range(chunks)]
    agg: Dict[tuple, Dict[str, Any]] = {}
    for ni, gi, g, ttm, c, cls, plans, fes, dt, side, leads in common.parallel(one, jobs):
        a = agg.setdefault((ni, gi, ttm), {"cls": [], "cls40": [], "plans": [], "fe": [], "sec": 0.0, "g": g,
                                           "side": [], "lead": []})
        a["lead"] += leads
        a["side"].append(side)
        a["cls"].append(cls)
        a["cls40"].append(cls[: len(plans)])
        a["plans"].append(plans)
        a["fe"].append(fes)
        a["sec"] += dt
    return agg


def _tables(agg, res: Results, seeds: list, given: Optional[list], n_goals: int,
            log) -> Tuple[np.ndarray, Dict[int, np.ndarray]]:
    """One CSV row per cell and the summary; returns P(short) per (condition, network, goal) and
    the same for the best of B, per B."""
    P = np.zeros((2, len(seeds), n_goals))
    PS = np.zeros((2, len(seeds), n_goals))  # by the side alone
    n_cell = min(sum(len(c) for c in a["cls"]) for a in agg.values())  # the samples each cell holds
    bests = [b for b in BEST_OF if b <= n_cell]
    PB = {b: np.zeros((2, len(seeds), n_goals)) for b in bests}
    for (ni, gi, ttm), a in sorted(agg.items()):
        cls, fe = np.concatenate(a["cls"]), np.concatenate(a["fe"])
        ps, pl, pn, pt = (float(np.mean(cls == k)) for k in ("short", "long", "none", "through"))
        P[1 if ttm else 0, ni, gi] = ps
        sizes = [len(c) for c in a["cls"]]  # each call's samples: its fraction's weight
        PS[1 if ttm else 0, ni, gi] = float(np.mean(a["side"]) if len(set(sizes)) == 1
                                            else np.average(a["side"], weights=sizes))
        best = {b: best_of_probability(cls == "short", fe, b) for b in bests}
        for b, v in best.items():
            PB[b][1 if ttm else 0, ni, gi] = v
        res.add(network_seed=seeds[ni], network=given[ni] if given else f"ar seed {seeds[ni]}", goal=gi + 1,
                goal_x=a["g"], ttm=ttm, samples=len(cls), p_short=ps, p_long=pl, p_through=pt, p_none=pn,
                p_short_side_rule=PS[1 if ttm else 0, ni, gi],
                mean_fe=float(np.mean(fe)),
                mean_fe_short=float(np.mean(fe[cls == "short"])) if np.any(cls == "short") else None,
                mean_fe_long=float(np.mean(fe[cls == "long"])) if np.any(cls == "long") else None,
                **{f"p_short_best_of_{b}": v for b, v in best.items()},
                marker_ahead_short=share_ahead(a["lead"], cls, "short"),
                marker_ahead_long=share_ahead(a["lead"], cls, "long"), seconds=a["sec"])
        log(f"  net {seeds[ni]} goal {gi + 1} (x={a['g']:.4f}) ttm={ttm}: P(short) {ps:.3f} "
            f"long {pl:.3f} through {pt:.3f} none {pn:.3f}; best of B " + " ".join(f"{b}:{v:.3f}" for b, v in best.items())
            + f" ({a['sec']:.1f} s)")
    res.summary = _summary(P, PS, PB)
    log(f"1D P(short) without TTM {P[0].mean():.3f} per goal {np.round(P[0].mean(axis=0), 3)}; "
        f"with TTM {P[1].mean():.3f} per goal {np.round(P[1].mean(axis=0), 3)}")
    log("1D P(short) of the best of B by free energy, without / with TTM: "
        + "; ".join(f"B={b} {PB[b][0].mean():.3f} / {PB[b][1].mean():.3f}" for b in PB))
    return P, PB


def _summary(P: np.ndarray, PS: np.ndarray, PB: Dict[int, np.ndarray]) -> Dict[str, Any]:
    """exp1d.json's summary from P(short) per (condition, network, goal): by the route rule, by
    the side alone, and of the best of B."""
    return {
        "p_short_without_ttm": P[0].mean(axis=0), "p_short_with_ttm": P[1].mean(axis=0),
        "p_short_without_ttm_mean": float(P[0].mean()), "p_short_with_ttm_mean": float(P[1].mean()),
        "p_short_per_network_without_ttm": P[0], "p_short_per_network_with_ttm": P[1],
        "p_short_side_rule_without_ttm_mean": float(PS[0].mean()),
        "p_short_side_rule_with_ttm_mean": float(PS[1].mean()),
        "best_of": {str(b): {"without_ttm_mean": float(PB[b][0].mean()), "with_ttm_mean": float(PB[b][1].mean()),
                             "without_ttm_per_goal": PB[b][0].mean(axis=0), "with_ttm_per_goal": PB[b][1].mean(axis=0),
                             "per_network_without_ttm": PB[b][0], "per_network_with_ttm": PB[b][1]}
                    for b in PB},
        "select_b": SELECT_B,
        "teaching_ratio_short": 0.5, "paper": {"without_ttm": "about 0.5", "with_ttm": "over 0.9"},
    }


def _figures(res: Results, out: Path, goals, P: np.ndarray, PB: Dict[int, np.ndarray], agg) -> None:
    """Fig. 17 (per-sample and best-of-``SELECT_B`` P(short), mean and sd over networks) and
    Fig. 15-style plan samples of network 0, goal 2."""
    from tglean_rs.experiments import figures

    def fig17(q: np.ndarray, name: str, title: str = "") -> None:
        # q: (condition, network, goal); the bars are the mean over networks, the spread their sd
        sd = q.std(axis=1) if q.shape[1] > 1 else (None, None)
        figures.short_path_probabilities(list(goals), q[0].mean(axis=0), q[1].mean(axis=0),
                                         str(res.file(out / name)), sd[0], sd[1], title=title)

    fig17(P, "fig17_short_path.png")
    if SELECT_B in PB:
        fig17(PB[SELECT_B], f"fig17_short_path_best_of_{SELECT_B}.png",
              title=f"plan = best of {SELECT_B} samples by free energy")
    for ttm, name in ((0.0, "no_ttm"), (TTM_K, "ttm")):
        a = agg[(0, 1, ttm)]
        figures.plan_samples(np.concatenate(a["plans"]), np.concatenate(a["cls40"]) == "short",
                             a["g"], str(res.file(out / f"fig15_samples_{name}.png")),
                             title=f"goal 2, {'TTM k=0.1' if ttm else 'no TTM'}")
