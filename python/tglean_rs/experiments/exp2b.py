"""Experiment 2B (paper Sec. 4.2.2): goal inference from the head angles alone.

Demonstrations: ``n_each`` grasp-place and ``n_each`` grasp-swing trajectories of the scripted
teacher generated with a seed other than the training data's (``data_seed``, default 1: untrained
object positions and goals). The world API has no kinematic object mover (the object moves only by
contact), so the observed head angles are built in one of two ways (``source``):

- ``"teacher"``: the head angles the teacher's robot recorded (dataset dims 14-15) while it moved
  the object itself. The robot is not still here: its hip turns, and the head angles include that.
- ``"still"``: the object's recorded path (``object_path``) as if moved by an experimenter, seen by
  a robot that stays in its home posture: the head's tracking angles computed from the home
  torso pose and the object centre (the world's closed-form tracking rule, ``head.rs``), exact
  tracking (no lag, no noise). This is the paper's protocol, but the
  network never saw a still robot's head angles for a moving object, so it is harder.

A :class:`tglean_rs.GoalInferencer` (window 100, 100 iterations, lr 0.1; observed dims 14-15)
runs over the 100 rows. Per step the expected goal at the current row (g_alpha, place, swing) is
read; the category is the larger one-hot value. A trial counts as correct when the category (and for
place, |g_alpha error| <= ``alpha_tol``) is right at every step from some step s on until the
motion ends (place: the teacher's distal step, when the object rests on the platform; swing: the
last row), with s at least ``min_stable`` steps before that end.
"""

from __future__ import annotations

import time
from typing import Optional

import numpy as np

from tglean_rs.experiments import common
from tglean_rs.experiments import humanoid_loop as hl
from tglean_rs.worlds import humanoid as hw


def _rot(q):
    return hw._rot(q)


def still_head_angles(object_path: np.ndarray) -> np.ndarray:
    """(steps, 2) pan/tilt that centre each object position (steps, 3) in the camera of a robot in
    its home posture (the world's tracking rule with the home torso pose)."""
    c = hw.constants()
    w = hw.Humanoid((0.3, 0.0), 0.0)
    names = c["joint_names"]
    poses = w.link_poses()
    torso = poses[names.index("hip_pitch")]
    R = _rot(torso[3:])
    p_tilt = poses[names.index("head_tilt"), :3]
    v = (np.asarray(object_path) - p_tilt) @ R  # R^T (x - p) for row vectors
    pan = np.arctan2(v[:, 1], v[:, 0])
    tilt = np.arctan2(-v[:, 2], np.hypot(v[:, 0], v[:, 1]))
    lim = c["joint_limits"]
    return np.stack([np.clip(pan, *lim[14]), np.clip(tilt, *lim[15])], 1)


def stable_from(correct: np.ndarray, end: int) -> Optional[int]:
    """First step s such that ``correct[s:end]`` is all True (None if none)."""
    ok = np.asarray(correct[:end], bool)
    if not ok.size or not ok[-1]:
        return None
    bad = np.where(~ok)[0]
    return int(bad[-1] + 1) if bad.size else 0


def _plot(rows, traces, path, source):
    from tglean_rs._extras import pyplot

    plt = pyplot()

    fig, ax = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for r in rows:
        eg = traces[f"expected_goal_{r['trial']}"]
        a = ax[0] if r["kind"] == "place" else ax[1]
        a.plot(eg[:, 1] - eg[:, 2], lw=1, label=f"{r['kind']} {r['trial']}" + (" ok" if r["correct"] else ""))
        if r["kind"] == "place":
            a.axvline(r["motion_end"], color="gray", lw=0.5, ls=":")
    for a, t in zip(ax, ["place demonstrations", "swing demonstrations"]):
        a.axhline(0, color="k", lw=0.5)
        a.set_ylabel("place - swing")
        a.set_title(f"{t} ({source} head angles)", fontsize=9)
        a.legend(fontsize=6, ncol=3)
    ax[1].set_xlabel("step")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def run(network=None, out_dir: str = "results/exp2b", n_each: int = 5, data_seed: int = 1,
        source: str = "teacher", iterations: int = 100, seed: int = 0, steps: int = 100,
        alpha_tol: float = 0.25, min_stable: int = 5, demos: Optional[dict] = None,
        scaling: Optional[dict] = None, verbose: bool = True, quick: bool = False) -> dict:
    if source not in ("teacher", "still"):
        raise ValueError("source must be 'teacher' or 'still'")
    common.check_seeds("seed", seed, len(demos["goal"]) if demos is not None else 2 * n_each)  # seed + i
    t_start = time.perf_counter()
    common.check_writable(common.output_dir(out_dir), f"exp2b_{source}")  # before the network is loaded
    net, net_path = hl.load_network(network)
    sc = scaling or hl.scaling_for(network)
    if not sc:
        import warnings

        warnings.warn(f"exp2b: no input scaling for network {network!r} (none given, no scaling.json beside "
                      "it): using the shipped network's, right only for a network trained on the default "
                      "teaching set", stacklevel=2)
        sc = hl.load_scaling()
    lo, hi = np.asarray(sc["lo"]), np.asarray(sc["hi"])
    config = {"network": net_path, "network_epoch": int(net.epoch), "quick": quick,
              "scaling": {"lo": lo.tolist(), "hi": hi.tolist()},
              "source": source, "n_each": n_each, "data_seed": data_seed,
              "demos": (str(demos.get("source", "given")) if demos is not None
                        else f"generated (data_seed {data_seed}, {n_each} each)"),
              "seed": seed, "iterations": iterations, "steps": steps, "window": 100, "lr": 0.1,
              "alpha_tol": alpha_tol, "min_stable": min_stable}
    name = f"exp2b_{source}"
    written = hl.results(out_dir, name, config, t_start)  # status incomplete until the end
    d = demos or hw.dataset(seed=data_seed, n_place=n_each, n_swing=n_each)
    rows, plan_t, traces = [], [], {}
    for i in range(len(d["goal"])):
        obs = _observed_head(d, i, source, (lo, hi))[:steps]
        row, eg, res = _infer_demo(net, d, i, obs, dict(iterations=iterations, seed=seed + i, alpha_tol=alpha_tol,
                                                        min_stable=min_stable, source=source))
        rows.append(row)
        plan_t.append(row["step_s"])
        if verbose:
            end = row["motion_end"]
            print(f"{row['kind']} {i}: goal {row['goal']} stable from {row['stable_from']} (category from "
                  f"{row['category_stable_from']}) of end {end} -> {'OK' if row['correct'] else 'no'}; final "
                  f"(a {eg[end - 1, 0]:+.2f}, place {eg[end - 1, 1]:.2f}, swing {eg[end - 1, 2]:.2f})", flush=True)
        traces[f"expected_goal_{i}"] = eg
        traces[f"free_energy_{i}"] = np.array([r.free_energy for r in res])
        traces[f"observed_{i}"] = obs
    np_ = sum(r["correct"] for r in rows if r["kind"] == "place")
    ns = sum(r["correct"] for r in rows if r["kind"] == "swing")
    results = {"place_correct": int(np_), "swing_correct": int(ns),
               "place_category_correct": int(sum(r["category_correct"] for r in rows if r["kind"] == "place")),
               "step_mean_s": float(np.mean(plan_t)), "period_s": hw.CONTROL_PERIOD,
               "paper": {"place": 0.6, "swing": 1.0}}
    traces_path = f"{out_dir}/{name}_traces.npz"
    np.savez_compressed(traces_path, **traces)
    hl.fill(written, rows, results, [traces_path])
    hl.write_with_figure(written, lambda path: _plot(rows, traces, path, source), f"{name}.png")
    summary = dict(config, **results, wall_s=written.timing["total_seconds"])
    if verbose:
        print(f"2B ({source}): place {np_}/{n_each} (category {summary['place_category_correct']}), swing {ns}/{n_each}")
    return summary


def _observed_head(d: dict, i: int, source: str, scaling) -> np.ndarray:
    """Demonstration ``i``'s head angles, scaled into the softmax range: the teacher's recorded
    ones, or those of a still robot whose head tracks the object's recorded path."""
    lo, hi = scaling
    if source == "teacher":
        head = np.asarray(d["raw"])[i, :, 14:16]
    else:
        head = still_head_angles(np.asarray(d["object_path"])[i])
    return -1.0 + 2.0 * (head - lo[14:16]) / (hi[14:16] - lo[14:16])


def _infer_demo(net, d: dict, i: int, obs: np.ndarray, c: dict):
    """Goal inference over demonstration ``i``'s observed head angles ``obs``: (CSV row, expected
    goal per step, the step results). A place is read right when the category reads place and
    g_alpha is within ``alpha_tol``, from a step at least ``min_stable`` before the motion ends
    (the distal step) to that end; a swing when the category reads swing."""
    import tglean_rs

    g = d["goal"][i]
    kind = "swing" if g is None else "place"
    gi = tglean_rs.GoalInferencer(net, window=100, iterations=c["iterations"], lr=0.1, seed=c["seed"],
                                  observed_dims=[14, 15], goal_dims=hl.GOAL_DIMS, marker_dim=hl.MARKER_DIM)
    t0 = time.perf_counter()
    res = gi.run(obs)
    el = time.perf_counter() - t0
    eg = np.array([np.asarray(r.expected_goal)[max(0, r.past - 1)] for r in res])
    is_place = eg[:, 1] > eg[:, 2]
    if kind == "place":
        correct = is_place & (np.abs(eg[:, 0] - g) <= c["alpha_tol"])
        cat_ok = is_place
        ds = d["distal_step"][i]
        end = int(min(len(res), ds if ds is not None and np.isfinite(ds) else len(res)))
    else:
        correct = cat_ok = ~is_place
        end = len(res)
    s = stable_from(correct, end)
    s_cat = stable_from(cat_ok, end)
    row = {"kind": kind, "trial": i, "goal": g, "object_x": d["object_start"][i][0],
           "object_y": d["object_start"][i][1], "source": c["source"], "motion_end": end,
           "stable_from": s, "correct": bool(s is not None and s <= end - c["min_stable"]),
           "category_stable_from": s_cat,
           "category_correct": bool(s_cat is not None and s_cat <= end - c["min_stable"]),
           "final_g_alpha": float(eg[end - 1, 0]), "final_place": float(eg[end - 1, 1]),
           "final_swing": float(eg[end - 1, 2]),
           "fe_first": float(res[0].free_energy), "fe_last": float(res[end - 1].free_energy),
           "step_s": el / len(res)}
    return row, eg, res


def main(argv=None):
    import argparse

    from tglean_rs.cli import nonnegative_int, positive_int, seed_int

    ap = argparse.ArgumentParser(prog="tglean exp2b", description="Experiment 2B on the simulated humanoid")
    ap.add_argument("--network", default=None)
    ap.add_argument("--out", default="results/exp2b")
    ap.add_argument("--scaling", default=None,
                    help="the network's scaling.json (default: the one beside the checkpoint, else "
                         "the shipped one)")
    ap.add_argument("--n-each", type=positive_int, default=None, help="default 5 (--quick: 1)")
    ap.add_argument("--data-seed", type=seed_int, default=1)
    ap.add_argument("--source", default="both", choices=["teacher", "still", "both"])
    ap.add_argument("--iterations", type=positive_int, default=None, help="default 100 (--quick: 20)")
    ap.add_argument("--quick", action="store_true",
                    help="1 demonstration each, 20 iterations (options given explicitly are kept)")
    a = ap.parse_args(argv)
    for k, quick, full in (("n_each", 1, 5), ("iterations", 20, 100)):
        if getattr(a, k) is None:
            setattr(a, k, quick if a.quick else full)
    scaling = hl.scaling_for(a.network, a.scaling)
    demos = hw.dataset(seed=a.data_seed, n_place=a.n_each, n_swing=a.n_each)
    demos["source"] = f"generated (data_seed {a.data_seed}, {a.n_each} each)"  # as run() would make them
    for s in (["teacher", "still"] if a.source == "both" else [a.source]):
        run(a.network, a.out, a.n_each, a.data_seed, s, a.iterations, demos=demos, scaling=scaling, quick=a.quick)


if __name__ == "__main__":
    main()
