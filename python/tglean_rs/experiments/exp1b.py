"""Experiment 1B (paper Sec. 4.1.2, Table 2, Fig. 10): plan generation and execution for
reaching and cycling with one network trained on dataset ``a``.

- Reaching: ``goals`` random untrained goal x in [0.2, 0.8] (seeded); NRMSD = RMS of the final
  position's distance to (gx, 0.9) over the trials / 0.6.
- Cycling: ``cycles`` cw and ``cycles`` ccw runs (planner seeds differ) of 69 moves; NRMSD = RMS
  over the 70 steps and the two exteroception dims of the executed minus the teaching trajectory,
  each dim divided by its range over dataset ``a``; averaged over the runs.
- Goal vector (goal x, category): reach (gx, +1), cw (0, 0), ccw (0, -1).
- Execution: the reference scripts' plan smoothing (spec/planning.md) by default. Without it the
  result hangs on rounding: with the shipped network the reach to gx 0.770 passes the obstacle in
  one build and stops at its corner in the next (NRMSD 0.028 vs 0.238, docs/results-exp1.md);
  with it both kernel paths give 0.032-0.033. ``smooth=False`` (``--no-smooth``) for the raw plan.
- ``calibrated=True`` (``--calibrated-decode``): the agent follows the plan decoded through the
  inverse of the expectation decoding's bias (``Planner(calibrated_decode=True)``); the spec's
  plain expectation is the default.

Writes exp1b.csv / exp1b.json, fig10_{reach,cw,ccw}.png and exp1b_episodes.gif.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Dict, Optional

import numpy as np

from tglean_rs.experiments import common
from tglean_rs.experiments.common import A_CCW_ROW, A_CW_ROW, CCW, CW, Results
from tglean_rs.worlds import mobile2d

PAPER = {"reaching": 0.033241, "cycling": 0.028158}

#: ``plan_samples``: plan samples of the planner (``Planner(samples=...)``); 1 is the
#: paper's protocol. ``commit``: with several samples,
#: execute throughout the sample that was best at the episode's first call, optimising only it
#: from the second call (the planner's default); False: each call's best (``Planner(commit=False)``).
FULL = dict(epochs=100000, goals=10, cycles=5, iterations=500, animate_every=1, smooth=True, calibrated=False,
            plan_samples=1, commit=True)
QUICK = dict(epochs=0, goals=2, cycles=1, iterations=60, animate_every=6, smooth=True, calibrated=False,
             plan_samples=1, commit=True)


def run(out: Path, quick: bool = False, network: Optional[str] = None, seed: int = 0,
        goal_seed: int = 1, cache: Optional[Path] = None, animate: bool = True, quiet: bool = False,
        **overrides: Any) -> Dict[str, Any]:
    """Runs Experiment 1B; returns the summary dict. ``network``: a checkpoint to use instead of
    training (quick size uses the shipped 1B network when no network is given)."""
    log = common.log_to_stdout(quiet)
    p = dict(QUICK if quick else FULL)
    p.update({k: v for k, v in overrides.items() if v is not None})
    out = Path(out)
    given = common.load_network_2d(network) if network else None  # checked before the results are begun
    res = Results(out, "exp1b", dict(p, seed=seed, goal_seed=goal_seed, network=network, quick=quick,
                                     dataset="a", planner="Planner(window=70, lr=0.04, kappa=1/W)"))
    data = mobile2d.dataset("a")
    t0 = time.perf_counter()
    net, res.config["network_source"] = _network(p, network, given, seed, cache or out / "networks", log)
    res.time("network_seconds", time.perf_counter() - t0)
    goals = common.untrained_goals(p["goals"], goal_seed, common.trained_goal_xs(data))
    t1 = time.perf_counter()
    done = _episodes(net, p, goals)
    res.time("episodes_seconds", time.perf_counter() - t1)
    first = _score(done, res, data, goals, log)
    res.write_with_figures(lambda: _figures(first, res, out, p["animate_every"] if animate else None),
                           "figures_seconds")
    return res.summary


def _network(p: Dict[str, Any], network: Optional[str], given, seed: int, cache: Path, log):
    """(network, where it came from): ``given``, the checkpoint ``network`` loaded, the shipped
    1B network (epochs <= 0) or one trained on ``a`` (cached)."""
    if given is not None:
        return given, str(network)
    if p["epochs"] <= 0:
        return common.load_shipped("exp1b"), "shipped exp1b_a.tgl"
    source = common.network_source("a", seed, p["epochs"], cache)
    log(f"1B: network on a for {p['epochs']} epochs (seed {seed})")
    return common.get_network("a", seed, p["epochs"], cache, log), source


def _episodes(net, p: Dict[str, Any], goals) -> list:
    """One closed-loop episode per reaching goal and ``p["cycles"]`` per cycling direction, each
    with its own planner seed: (kind, goal, seed, episode, seconds) in that order."""
    jobs = [("reach", float(g), i) for i, g in enumerate(goals)]
    jobs += [("cw", CW, 100 + k) for k in range(p["cycles"])]
    jobs += [("ccw", CCW, 200 + k) for k in range(p["cycles"])]

    def one(kind: str, g: float, pseed: int):
        ts = time.perf_counter()
        kw = dict(iterations=p["iterations"], seed=pseed, smooth=p["smooth"], calibrated_decode=p["calibrated"],
                  samples=p["plan_samples"], commit=p["commit"])
        ep = common.reach(net, g, **kw) if kind == "reach" else common.cycle(net, g, **kw)
        return kind, g, pseed, ep, time.perf_counter() - ts

    return common.parallel(one, jobs)


def _score(done: list, res: Results, data: np.ndarray, goals: np.ndarray, log) -> Dict[str, Any]:
    """A CSV row per episode (reaching: the final position's error; cycling: NRMSD against the
    teaching cycle) and the summary; returns the first episode of each kind for the figures."""
    ranges = common.dataset_ranges(data)
    finals, gxs, cyc = [], [], {"cw": [], "ccw": []}
    first: Dict[str, Any] = {}
    for kind, g, pseed, ep, dt in done:
        first.setdefault(kind, (g, ep))
        if kind == "reach":
            err = float(common.reach_errors(ep.final_position[None], [g])[0])
            finals.append(ep.final_position)
            gxs.append(g)
            res.add(kind=kind, goal_x=g, planner_seed=pseed, steps=len(ep.results), stopped=ep.stopped,
                    final_x=ep.final_position[0], final_y=ep.final_position[1], error=err,
                    nrmsd=err / common.GOAL_RANGE, residual_fe=ep.results[-1].free_energy,
                    distal_step=ep.results[-1].distal_step, seconds=dt)
            log(f"  reach gx={g:.4f}: final ({ep.final_position[0]:.4f}, {ep.final_position[1]:.4f}) "
                f"err {err:.4f} in {len(ep.results)} steps ({dt:.1f} s)")
        else:
            row = A_CW_ROW if kind == "cw" else A_CCW_ROW
            nr = common.cycle_nrmsd(ep.positions, data[row], ranges)
            cyc[kind].append(nr)
            res.add(kind=kind, goal_x=0.0, planner_seed=pseed, steps=len(ep.results), stopped=ep.stopped,
                    final_x=ep.final_position[0], final_y=ep.final_position[1], nrmsd=nr,
                    residual_fe=ep.results[-1].free_energy, stop_rule_fired=len(ep.stop_fired), seconds=dt)
            log(f"  {kind} seed {pseed}: NRMSD {nr:.5f} ({dt:.1f} s)")
    reach_n = common.reach_nrmsd(np.array(finals), gxs)
    cyc_all = cyc["cw"] + cyc["ccw"]
    res.summary = {
        "nrmsd_reaching": reach_n,
        "nrmsd_cycling": float(np.mean(cyc_all)),
        "nrmsd_cycling_cw": float(np.mean(cyc["cw"])),
        "nrmsd_cycling_ccw": float(np.mean(cyc["ccw"])),
        "nrmsd_cycling_max_run": float(np.max(cyc_all)),
        "reach_max_error": float(np.max(common.reach_errors(np.array(finals), gxs))),
        "reach_all_stopped": bool(all(r["stopped"] for r in res.rows if r["kind"] == "reach")),
        "goals": goals,
        "paper": PAPER,
        "beats_paper": bool(reach_n <= PAPER["reaching"] and np.mean(cyc_all) <= PAPER["cycling"]),
    }
    log(f"1B NRMSD reaching {reach_n:.6f} (paper {PAPER['reaching']}), cycling {np.mean(cyc_all):.6f} "
        f"(paper {PAPER['cycling']})")
    return first


def _figures(first: Dict[str, Any], res: Results, out: Path, animate_every: Optional[int]) -> None:
    """Fig. 10 for the first reach, cw and ccw episode; with ``animate_every`` their GIF (and MP4)."""
    from tglean_rs.experiments import figures

    for kind in ("reach", "cw", "ccw"):
        g, ep = first[kind]
        goal = (g, 1.0) if kind == "reach" else (0.0, g)
        f = res.file(out / f"fig10_{kind}.png")
        figures.episode_frame(ep.positions, ep.results, len(ep.results) - 1, goal, title=f"1B {kind}", path=str(f))
    if animate_every is None:
        return
    from tglean_rs.experiments import animate as anim

    frames = []
    for kind in ("reach", "cw", "ccw"):
        g, ep = first[kind]
        goal = (g, 1.0) if kind == "reach" else (0.0, g)
        frames += anim.fast_frames(ep.positions, ep.results, goal, title=f"1B {kind}", every=animate_every)
    for f in anim.write_gif(frames, out / "exp1b_episodes.gif"):
        res.file(f)
