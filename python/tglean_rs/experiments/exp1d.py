"""Experiment 1D (paper Sec. 4.1.4, eq. 14, Fig. 17): travel-time minimisation makes the
ill-posed planning of dataset ``ar`` well-posed.

``networks`` networks trained on ``ar`` (25 reaches, short and long paths alternating); 4
untrained test goals away from the edges and the centre; for each goal ``samples`` plans from
the start (one planning call of ``iterations`` iterations, samples batched in the call, in
``chunks`` calls with different noise seeds), without TTM and with TTM (k = 0.1). A plan is
"short" when its route passes the obstacle on the goal's side: the decoded position at the first
plan row with y >= 0.5 (the obstacle's height) lies on the goal's side of x = 0.5; plans that
never get there are "none" (counted as not short).

Writes exp1d.csv (per network, goal, condition), exp1d.json, fig17_short_path.png and
fig15_samples_<cond>.png.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Dict, Optional

import numpy as np

from tglean_rs import Planner
from tglean_rs.experiments import common
from tglean_rs.experiments.common import REACH, Results
from tglean_rs.worlds import Mobile2D, mobile2d

GOALS = (0.3125, 0.4125, 0.5875, 0.6875)
TTM_K = 0.1
#: ``prior_init``: start each plan's posterior on a path of the network's prior
#: (``Planner(prior_init=True)``) instead of A = 0, the spec's (the default).
FULL = dict(epochs=100000, networks=3, samples=1000, chunks=4, iterations=500, prior_init=False)
QUICK = dict(epochs=300, networks=1, samples=16, chunks=2, iterations=40, prior_init=False)


def route_side(plan: np.ndarray) -> str:
    """'left' / 'right' of the obstacle where the plan first reaches y >= 0.5, else 'none'."""
    xy = mobile2d.from_polar(np.asarray(plan)[:, :2])
    idx = np.nonzero(xy[:, 1] >= 0.5)[0]
    if len(idx) == 0:
        return "none"
    return "left" if xy[idx[0], 0] < 0.5 else "right"


def classify(plans: np.ndarray, gx: float) -> np.ndarray:
    """'short' / 'long' / 'none' per plan (samples, W, dims)."""
    goal_side = "left" if gx < 0.5 else "right"
    out = []
    for p in plans:
        s = route_side(p)
        out.append("none" if s == "none" else ("short" if s == goal_side else "long"))
    return np.array(out)


def run(out: Path, quick: bool = False, cache: Optional[Path] = None, quiet: bool = False,
        goals=GOALS, **overrides: Any) -> Dict[str, Any]:
    log = common.log_to_stdout(quiet)
    p = dict(QUICK if quick else FULL)
    p.update({k: v for k, v in overrides.items() if v is not None})
    out = Path(out)
    cache = Path(cache) if cache else out / "networks"
    seeds = list(range(p["networks"]))
    res = Results(out, "exp1d", dict(p, goals=list(goals), ttm_k=TTM_K, seeds=seeds, dataset="ar", quick=quick))
    t0 = time.perf_counter()
    log(f"1D: {len(seeds)} networks on ar, {p['epochs']} epochs")
    nets = common.parallel(common.get_network, [("ar", s, p["epochs"], cache, log) for s in seeds])
    res.time("training_seconds", time.perf_counter() - t0)
    start = np.asarray(Mobile2D().observe(), dtype=np.float64)
    per = p["samples"] // p["chunks"]

    def one(ni: int, gi: int, g: float, ttm: float, chunk: int):
        ts = time.perf_counter()
        pl = Planner(nets[ni], iterations=p["iterations"], samples=per, ttm=ttm, prior_init=p["prior_init"],
                     seed=10_000 * ni + 1000 * gi + 10 * chunk + (1 if ttm else 0))
        r = pl.step(start, (g, REACH))
        plans = np.asarray(r.plans)
        return ni, gi, g, ttm, chunk, classify(plans, g), plans[:40], np.asarray(r.free_energies), \
            time.perf_counter() - ts

    jobs = [(ni, gi, float(g), ttm, c) for ni in range(len(seeds)) for gi, g in enumerate(goals)
            for ttm in (0.0, TTM_K) for c in range(p["chunks"])]
    t1 = time.perf_counter()
    done = common.parallel(one, jobs)
    res.time("planning_seconds", time.perf_counter() - t1)
    agg: Dict[tuple, Dict[str, Any]] = {}
    for ni, gi, g, ttm, c, cls, plans, fes, dt in done:
        a = agg.setdefault((ni, gi, ttm), {"cls": [], "cls40": [], "plans": [], "fe": [], "sec": 0.0, "g": g})
        a["cls"].append(cls)
        a["cls40"].append(cls[: len(plans)])
        a["plans"].append(plans)
        a["fe"].append(fes)
        a["sec"] += dt
    P = np.zeros((2, len(seeds), len(goals)))
    for (ni, gi, ttm), a in sorted(agg.items()):
        cls = np.concatenate(a["cls"])
        ps, pl, pn = (float(np.mean(cls == k)) for k in ("short", "long", "none"))
        P[1 if ttm else 0, ni, gi] = ps
        res.add(network_seed=seeds[ni], goal=gi + 1, goal_x=a["g"], ttm=ttm, samples=len(cls), p_short=ps,
                p_long=pl, p_none=pn, mean_fe=float(np.mean(np.concatenate(a["fe"]))), seconds=a["sec"])
        log(f"  net {seeds[ni]} goal {gi + 1} (x={a['g']:.4f}) ttm={ttm}: P(short) {ps:.3f} "
            f"long {pl:.3f} none {pn:.3f} ({a['sec']:.1f} s)")
    p_no, p_ttm = P[0].mean(axis=0), P[1].mean(axis=0)
    res.summary = {
        "p_short_without_ttm": p_no, "p_short_with_ttm": p_ttm,
        "p_short_without_ttm_mean": float(P[0].mean()), "p_short_with_ttm_mean": float(P[1].mean()),
        "p_short_per_network_without_ttm": P[0], "p_short_per_network_with_ttm": P[1],
        "teaching_ratio_short": 0.5, "paper": {"without_ttm": "about 0.5", "with_ttm": "over 0.9"},
    }
    log(f"1D P(short) without TTM {P[0].mean():.3f} per goal {np.round(p_no, 3)}; "
        f"with TTM {P[1].mean():.3f} per goal {np.round(p_ttm, 3)}")
    from tglean_rs.experiments import figures

    sd = (P.std(axis=1) if len(seeds) > 1 else None)
    figures.short_path_probabilities(list(goals), p_no, p_ttm, str(res.file(out / "fig17_short_path.png")),
                                     None if sd is None else sd[0], None if sd is None else sd[1])
    for ttm, name in ((0.0, "no_ttm"), (TTM_K, "ttm")):
        a = agg[(0, 1, ttm)]
        figures.plan_samples(np.concatenate(a["plans"]), np.concatenate(a["cls40"]) == "short",
                             a["g"], str(res.file(out / f"fig15_samples_{name}.png")),
                             title=f"goal 2, {'TTM k=0.1' if ttm else 'no TTM'}")
    res.write()
    return res.summary
