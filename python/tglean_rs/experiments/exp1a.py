"""Experiment 1A (paper Sec. 4.1.1, Fig. 8): generalisation of reaching to untrained goals vs
the number of training goals.

Datasets lr (25 goals), lr2 (13), lr4 (7), lr8 (4); ``seeds`` networks per dataset; each network
reaches the same ``goals`` untrained goal x drawn uniformly from [0.2, 0.8] (seeded). Per dataset:
the goal NRMSD (RMS final-position error over all trials of its networks / 0.6), its spread over
seeds (and the mean of the per-network NRMSDs, which the pooled RMS bounds from above), and the
mean residual plan free energy: F_plan of the call at arrival, the first call made within one
step (0.025) of the reach's final position. For a reach that stopped that is a call or more
before the stopping one (the last move is at most 0.025); a reach that runs on to the step limit
after arriving is scored where it arrived, not after its window has slid further. Reaches execute the smoothed plan (as 1B; ``smooth=False``
/ ``--no-smooth`` for the raw plan).

Writes exp1a.csv (one row per trial), exp1a_table.csv (one row per dataset), exp1a.json and
fig8_generalisation.png.
"""

from __future__ import annotations

import csv
import time
from pathlib import Path
from typing import Any, Dict, List, Optional

import numpy as np

from tglean_rs.experiments import common
from tglean_rs.experiments.common import Results
from tglean_rs.worlds import mobile2d

DATASETS = ("lr", "lr2", "lr4", "lr8")
FULL = dict(epochs=100000, seeds=5, goals=10, iterations=500, max_steps=70, smooth=True, calibrated=False)
QUICK = dict(epochs=300, seeds=1, goals=1, iterations=40, max_steps=45, smooth=True, calibrated=False)


def arrival_call(ep, tol: float = 0.025) -> int:
    """0-based index of the first call made within ``tol`` of the episode's final position."""
    pos = np.asarray(ep.positions)[: len(ep.results)]
    near = np.nonzero(np.hypot(*(pos - ep.final_position).T) <= tol)[0]
    return int(near[0]) if len(near) else len(ep.results) - 1


def run(out: Path, quick: bool = False, cache: Optional[Path] = None, goal_seed: int = 7,
        quiet: bool = False, datasets=DATASETS, **overrides: Any) -> Dict[str, Any]:
    log = common.log_to_stdout(quiet)
    p = dict(QUICK if quick else FULL)
    p.update({k: v for k, v in overrides.items() if v is not None})
    out = Path(out)
    cache = Path(cache) if cache else out / "networks"
    seeds = list(range(p["seeds"]))
    res = Results(out, "exp1a", dict(p, datasets=list(datasets), seeds=seeds, goal_seed=goal_seed, quick=quick))

    t0 = time.perf_counter()
    jobs = [(ds, s, p["epochs"], cache, log) for ds in datasets for s in seeds]
    # the biggest datasets first, so the two workers finish together
    jobs.sort(key=lambda j: -len(mobile2d.dataset(j[0])))
    log(f"1A: {len(jobs)} networks, {p['epochs']} epochs each, {common.workers()} workers")
    res.config["networks"] = [common.network_source(*j[:4]) for j in jobs]
    nets = dict(zip([(j[0], j[1]) for j in jobs], common.parallel(common.get_network, jobs)))
    res.time("training_seconds", time.perf_counter() - t0)

    goals = common.untrained_goals(p["goals"], goal_seed)

    def one(ds: str, s: int, gi: int, g: float):
        ts = time.perf_counter()
        ep = common.reach(nets[(ds, s)], g, iterations=p["iterations"], seed=gi, max_steps=p["max_steps"],
                          smooth=p["smooth"], calibrated_decode=p["calibrated"])
        return ds, s, g, ep, time.perf_counter() - ts

    t1 = time.perf_counter()
    trials = common.parallel(one, [(ds, s, gi, float(g)) for ds in datasets for s in seeds
                                   for gi, g in enumerate(goals)])
    res.time("planning_seconds", time.perf_counter() - t1)
    for ds, s, g, ep, dt in trials:
        err = float(common.reach_errors(ep.final_position[None], [g])[0])
        arrival = arrival_call(ep)
        res.add(dataset=ds, training_goals=len(mobile2d.dataset(ds)), seed=s, goal_x=g, steps=len(ep.results),
                stopped=ep.stopped, final_x=ep.final_position[0], final_y=ep.final_position[1], error=err,
                nrmsd=err / common.GOAL_RANGE, arrival_call=arrival + 1,
                residual_fe=ep.results[arrival].free_energy, last_call_fe=ep.results[-1].free_energy, seconds=dt)
    table = [_dataset_row(ds, [r for r in res.rows if r["dataset"] == ds], seeds, log) for ds in datasets]
    with common.replacing(res.file(out / "exp1a_table.csv"), newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(table[0]))
        w.writeheader()
        w.writerows(table)
    res.summary = {"table": table, "goals": goals}
    res.write_with_figures(lambda: _figure(table, res, out))
    return res.summary


def _figure(table: List[Dict[str, Any]], res: Results, out: Path) -> None:
    """Fig. 8: generalisation against the number of training goals."""
    from tglean_rs.experiments import figures

    figures.generalisation(table, str(res.file(out / "fig8_generalisation.png")))


def _dataset_row(ds: str, rows: List[Dict[str, Any]], seeds: List[int], log) -> Dict[str, Any]:
    """The 1A table's row for one dataset: NRMSD over all its trials and its spread over the
    seeds, the residual free energy, the share of episodes the stop rule ended."""
    fin = np.array([[r["final_x"], r["final_y"]] for r in rows])
    gx = [r["goal_x"] for r in rows]
    per_seed = [common.reach_nrmsd(np.array([[r["final_x"], r["final_y"]] for r in rows if r["seed"] == s]),
                                   [r["goal_x"] for r in rows if r["seed"] == s]) for s in seeds]
    fe_seed = [float(np.mean([r["residual_fe"] for r in rows if r["seed"] == s])) for s in seeds]
    t = {
        "dataset": ds,
        "training_goals": len(mobile2d.dataset(ds)),
        "networks": len(seeds),
        "trials": len(rows),
        "nrmsd": common.reach_nrmsd(fin, gx),
        "nrmsd_mean_seeds": float(np.mean(per_seed)),
        "nrmsd_std_seeds": float(np.std(per_seed)),
        "nrmsd_worst_seed": float(np.max(per_seed)),
        "residual_fe": float(np.mean([r["residual_fe"] for r in rows])),
        "residual_fe_std_seeds": float(np.std(fe_seed)),
        "stopped_fraction": float(np.mean([r["stopped"] for r in rows])),
    }
    log(f"  {ds:4s} ({t['training_goals']:2d} goals): NRMSD {t['nrmsd']:.5f} +- {t['nrmsd_std_seeds']:.5f}, "
        f"residual FE {t['residual_fe']:.4f}, stopped {t['stopped_fraction']:.2f}")
    return t
