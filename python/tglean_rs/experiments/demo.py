"""The demo: what the package does, in under a minute, with the shipped 1B network.

1. plans and executes (with the reference scripts' plan smoothing, as `tglean exp1b`) a reach to a
   random untrained goal, a clockwise and a counter-clockwise
   cycle (closed loop in the 2D world);
2. infers the goal online while observing one generated reach trajectory;
3. writes the Fig. 10-style figures, two inference figures (the last frame and the timeline)
   and one GIF of all four, and prints the
   NRMSD figures (a single reach/cycle each: the experiment ``tglean exp1b`` averages 10 + 10).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Dict, List, Optional

import numpy as np

from tglean_rs import GoalInferencer, Network
from tglean_rs.experiments import common
from tglean_rs.experiments.common import A_CCW_ROW, A_CW_ROW, CCW, CW, Results
from tglean_rs.worlds import mobile2d


def run(out: Path = Path("tglean_demo"), seed: Optional[int] = None, iterations: int = 300,
        network: Optional[str] = None, animate_every: int = 1, quiet: bool = False,
        cycle_steps: int = 69) -> Dict[str, Any]:
    log = common.log_to_stdout(quiet)
    t_start = time.perf_counter()
    if seed is None:
        seed = int(np.random.default_rng().integers(0, 2**31 - 1))
    out = Path(out)
    net = common.load_network_2d(network) if network else common.load_shipped("exp1b")  # checked first
    res = Results(out, "demo", dict(seed=seed, iterations=iterations, network=network or "shipped exp1b_a.tgl",
                                    cycle_steps=cycle_steps))
    data = mobile2d.dataset("a")
    gx = float(common.untrained_goals(1, seed, common.trained_goal_xs(data))[0])
    obs_set = mobile2d.dataset("gi_reach", seed % 1000)
    watched = obs_set[seed % len(obs_set)]
    log(f"tglean demo (seed {seed}, {iterations} planning iterations per step): reach to x={gx:.4f}, "
        f"a cw and a ccw cycle, and goal inference on a reach to x={watched[0, mobile2d.GOAL_X]:.4f}")
    done = _episodes(net, gx, watched, seed, iterations, cycle_steps)
    res.time("episodes_seconds", time.perf_counter() - t_start)
    for k, (r, dt) in done.items():
        res.time(f"{k}_seconds", dt)
    res.summary = _score(done, gx, watched, data)
    gifs = res.write_with_figures(lambda: _figures(done, gx, watched, res, out, animate_every), "figures_seconds")
    res.summary["total_seconds"] = time.perf_counter() - t_start
    res.write()
    _report(res.summary, gifs, out, log)
    return res.summary


def _episodes(net, gx: float, watched: np.ndarray, seed: int, iterations: int, cycle_steps: int) -> Dict[str, tuple]:
    """The reach, the two cycles and the inference on ``watched``: kind -> (episode or results,
    seconds)."""

    def job(kind: str):
        ts = time.perf_counter()
        if kind == "reach":
            r = common.reach(net, gx, iterations=iterations, seed=seed, smooth=True)
        elif kind in ("cw", "ccw"):
            r = common.cycle(net, CW if kind == "cw" else CCW, iterations=iterations, seed=seed, steps=cycle_steps,
                             smooth=True)
        else:
            r = GoalInferencer(net, iterations=iterations, seed=seed).run(np.ascontiguousarray(watched[:, :2]))
        return kind, r, time.perf_counter() - ts

    # the two longest first so both workers stay busy
    return dict((k, (r, dt)) for k, r, dt in common.parallel(job, [("cw",), ("ccw",), ("reach",), ("infer",)]))


def _score(done: Dict[str, tuple], gx: float, watched: np.ndarray, data: np.ndarray) -> Dict[str, Any]:
    """The reach's error and NRMSD, each cycle's NRMSD and the inference's last reading."""
    reach_ep = done["reach"][0]
    ranges = common.dataset_ranges(data)
    err = float(common.reach_errors(reach_ep.final_position[None], [gx])[0])
    inf = done["infer"][0]
    return {
        "goal_x": gx, "final_position": reach_ep.final_position, "reach_error": err, "reach_steps": len(reach_ep.results),
        "reach_stopped": reach_ep.stopped, "nrmsd_reach": err / common.GOAL_RANGE,
        "nrmsd_cw": common.cycle_nrmsd(done["cw"][0].positions, data[A_CW_ROW], ranges),
        "nrmsd_ccw": common.cycle_nrmsd(done["ccw"][0].positions, data[A_CCW_ROW], ranges),
        "inferred_category": inf[-1].category, "inferred_goal_x": inf[-1].goal_x, "true_goal_x": float(watched[0, mobile2d.GOAL_X]),
        "inferred_confidence": inf[-1].category_confidence,
    }


def _figures(done: Dict[str, tuple], gx: float, watched: np.ndarray, res: Results, out: Path,
             animate_every: int) -> List[Path]:
    """Fig. 10 per episode and for the inference, the inference timeline, and one GIF (and MP4)
    of all four; returns the animation files."""
    from tglean_rs.experiments import animate as anim
    from tglean_rs.experiments import figures

    frames = []
    for kind, goal in (("reach", (gx, 1.0)), ("cw", (0.0, CW)), ("ccw", (0.0, CCW))):
        ep = done[kind][0]
        figures.episode_frame(ep.positions, ep.results, len(ep.results) - 1, goal, title=f"demo {kind}",
                              path=str(res.file(out / f"demo_{kind}.png")))
        frames += anim.fast_frames(ep.positions, ep.results, goal, title=f"demo {kind}", every=animate_every)
    inf = done["infer"][0]
    wpos = mobile2d.from_polar(watched[:, :2])
    figures.episode_frame(wpos, inf, len(inf) - 1, None, title="demo goal inference", observed_only=True,
                          path=str(res.file(out / "demo_inference.png")))
    figures.inference_timeline(inf, str(res.file(out / "demo_inference_timeline.png")),
                               truth_cat=["reach"] * len(inf), truth_x=watched[:, mobile2d.GOAL_X], title="demo goal inference")
    frames += anim.fast_frames(wpos, inf, None, title="demo goal inference", every=animate_every, observed_only=True)
    gifs = anim.write_gif(frames, out / "demo.gif")
    for f in gifs:
        res.file(f)
    return gifs


def _report(sm: Dict[str, Any], gifs: List[Path], out: Path, log) -> None:
    fp = sm["final_position"]
    log(f"reach  to ({sm['goal_x']:.4f}, 0.9): final ({fp[0]:.4f}, {fp[1]:.4f}), "
        f"error {sm['reach_error']:.4f}, NRMSD {sm['nrmsd_reach']:.5f} ({sm['reach_steps']} steps, "
        f"stopped={sm['reach_stopped']})")
    log(f"cycle  cw : NRMSD {sm['nrmsd_cw']:.5f}   ccw: NRMSD {sm['nrmsd_ccw']:.5f}   (paper, averaged: reach 0.033241, "
        f"cycle 0.028158)")
    log(f"infer  watched a reach to x={sm['true_goal_x']:.4f}: inferred {sm['inferred_category']} "
        f"(confidence {sm['inferred_confidence']:.2f}), goal x {sm['inferred_goal_x']:.4f}")
    log(f"wrote {out}/demo_*.png, {', '.join(str(g) for g in gifs)} and demo.json in {sm['total_seconds']:.1f} s")
