"""Experiment 2A (paper Sec. 4.2.1): goal-directed plan generation and execution on the
simulated humanoid.

- Grasp-place: ``n_place`` random goal positions g_alpha ~ U(-1, 1) along the platform and random
  object positions in the workspace (continuous draws from ``seed``: not in the teaching set; the
  distance to the nearest teaching goal/start is reported). The planner runs online for 99 control
  steps (the teaching length), the world then settles 10 steps with the last targets held.
  NRMSD = RMS over trials of the distance (x, y) between the object's final centre and the goal
  point, divided by the teaching data's goal range along the platform (metres).
- Grasp-swing: ``n_swing`` random object positions; NRMSD of the swinging phase (rows 52-99, the
  teacher's swing phase, ``SWING_ROWS``) of the 14 measured joint angles against the closest teaching swing
  trajectory (same rows), each joint normalised by its range over the teaching data.

Motor target = unscale(next_sensory[:14]) + the squeeze offset estimated from the teaching data
(``humanoid_loop.squeeze_offset_from_data``; ``offset=False`` to send the bare prediction).
The simulation waits for the planner (the physics step follows each planning call), so the
accuracy numbers do not depend on the machine's speed; the planning and physics step times are
measured and reported against the 0.1 s control period.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from typing import Optional

import numpy as np

from tglean_rs.experiments import common
from tglean_rs.experiments import humanoid_loop as hl
from tglean_rs.worlds import humanoid as hw

# the teacher's swinging phase (rows 52-99: it carries the object to the swing point in 40-51)
SWING_ROWS = tuple(hw.constants()["swing_rows"])


def _planner(net, iterations, seed, head_weight: float = 1.0):
    import tglean_rs

    return tglean_rs.Planner(net, window=100, iterations=iterations, lr=0.1, samples=1, seed=seed,
                             sensory_dims=list(range(16)), goal_dims=hl.GOAL_DIMS,
                             marker_dim=hl.MARKER_DIM, dim_weights=hl.dim_weights(head_weight))


def place_draws(rng: np.random.Generator, starts: np.ndarray, n: int):
    """The place trials' (g_alpha, object xy), drawn in order from ``rng``: the goal uniform on
    [-1, 1], the object uniform in the box of the teaching starts ``starts`` (n, 2)."""
    lo, hi = starts.min(0), starts.max(0)
    return [(float(rng.uniform(-1, 1)), rng.uniform(lo, hi)) for _ in range(n)]


def swing_nrmsd(joints: np.ndarray, teach_raw: np.ndarray, rng_lo: np.ndarray, rng_hi: np.ndarray,
                rows=SWING_ROWS):
    """(NRMSD to the closest teaching trajectory, its index) for measured ``joints`` (>= 100, 14)
    against ``teach_raw`` (n, 100, >= 14)."""
    a, b = rows
    span = (rng_hi[:14] - rng_lo[:14])
    d = (joints[None, a:b, :14] - teach_raw[:, a:b, :14]) / span
    e = np.sqrt((d ** 2).mean(axis=(1, 2)))
    j = int(np.argmin(e))
    return float(e[j]), j


def swing_floor(teach_raw: np.ndarray, rng_lo: np.ndarray, rng_hi: np.ndarray) -> Optional[float]:
    """Mean over the teaching swings of :func:`swing_nrmsd` against the closest *other* one."""
    n = len(teach_raw)
    if n < 2:
        return None
    return float(np.mean([swing_nrmsd(teach_raw[i], np.delete(teach_raw, i, axis=0), rng_lo, rng_hi)[0]
                          for i in range(n)]))


def _plot(rows, traces, path, c):
    from tglean_rs._extras import pyplot

    plt = pyplot()

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    a = ax[0]
    px, hy = c["platform_x"], c["platform_half_y"]
    a.add_patch(plt.Rectangle((px[0], -hy), px[1] - px[0], 2 * hy, color="#7fa7d9", alpha=0.4))
    for r in rows:
        if r["kind"] != "place":
            continue
        o = traces[f"place{r['trial']}_object"]
        a.plot(o[:, 0], o[:, 1], lw=0.8)
        a.plot([r["goal_px"]], [r["goal_py"]], "gx")
        a.plot([o[-1, 0]], [o[-1, 1]], "ko", ms=3)
        a.plot([r["goal_px"], o[-1, 0]], [r["goal_py"], o[-1, 1]], "r-", lw=0.5)
    a.set_aspect("equal")
    a.set_xlabel("x (m)")
    a.set_ylabel("y (m)")
    a.set_title("grasp-place: object paths, goals (x), final (dot)", fontsize=9)
    a = ax[1]
    for r in rows:
        if r["kind"] != "swing":
            continue
        o = traces[f"swing{r['trial']}_object"]
        a.plot(o[:, 2], lw=1, label=f"swing {r['trial']} object z")
        j = traces[f"swing{r['trial']}_joints"]
        t = traces[f"swing{r['trial']}_closest_teach"]
        if t.size:
            a.plot(np.arange(len(t)), 0.3 + 0.1 * t[:, 3], "--", lw=0.8, label=f"teach l_sh_roll (closest)")
            a.plot(np.arange(len(j)), 0.3 + 0.1 * j[:, 3], lw=0.8, label=f"run l_sh_roll")
    a.axvline(SWING_ROWS[0], color="gray", lw=0.5, ls=":")
    a.set_xlabel("step")
    a.set_title("grasp-swing: object height; a joint (scaled x0.1, +0.3)", fontsize=9)
    a.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


@dataclass
class _Setup:
    """What every trial of a run shares: the network, the scaling, the teaching set's goals,
    starts and per-dim range, the world's constants and the squeeze and hold offsets."""

    net: object
    iterations: int
    head_weight: float
    steps: int
    lo: np.ndarray
    hi: np.ndarray
    raw: np.ndarray
    goals_t: np.ndarray
    swing_idx: np.ndarray
    starts: np.ndarray
    dmin: np.ndarray
    dmax: np.ndarray
    c: dict
    off: Optional[np.ndarray]
    hold: Optional[np.ndarray]

    def planner(self, seed: int):
        return _planner(self.net, self.iterations, seed, self.head_weight)


def _setup(net, network, data, scaling, *, iterations, head_weight, steps, offset, hold_gain) -> _Setup:
    raw = np.asarray(data["raw"])
    scaling = scaling or hl.scaling_for(network)
    if not scaling:
        import warnings

        warnings.warn(f"exp2a: no input scaling for network {network!r} (none given, no scaling.json beside "
                      "it): using the teaching data's lo/hi, right only for a network trained on this "
                      "teaching set", stacklevel=3)
    lo, hi = (np.asarray(scaling["lo"]), np.asarray(scaling["hi"])) if scaling else (np.asarray(data["lo"]), np.asarray(data["hi"]))
    goals_t = np.array([np.nan if g is None else g for g in data["goal"]], float)
    return _Setup(
        net=net, iterations=iterations, head_weight=head_weight, steps=steps, lo=lo, hi=hi, raw=raw,
        goals_t=goals_t, swing_idx=np.where(np.isnan(goals_t))[0], starts=np.asarray(data["object_start"]),
        dmin=raw.reshape(-1, raw.shape[-1]).min(0), dmax=raw.reshape(-1, raw.shape[-1]).max(0),
        c=hw.constants(), off=hl.squeeze_offset_from_data(data) if offset else None,
        hold=hold_gain * hl.squeeze_offset_from_data(data) if hold_gain else None)


#: The quick size's teaching set (place, swing trajectories of seed 0): the object positions'
#: range and the swings a trial is compared with.
QUICK_TEACHING = (12, 8)


def run(network=None, out_dir: str = "results/exp2a", n_place: int = 10, n_swing: int = 3,
        seed: int = 0, iterations: int = 100, steps: int = 99, offset: bool = True,
        hold_gain: float = 0.0, head_weight: float = 1.0,
        gif: bool = True, data: Optional[dict] = None, scaling: Optional[dict] = None,
        verbose: bool = True, quick: bool = False) -> dict:
    t_start = time.perf_counter()
    for name, v, most in (("hold_gain", hold_gain, 10.0), ("head_weight", head_weight, 1e6)):
        if not (0 <= v <= most):  # NaN too
            raise ValueError(f"{name} = {v} must be in [0, {most:g}]")
    common.check_seeds("seed", seed, max(n_place, 100 + n_swing if n_swing else 0))  # seed + k, seed + 100 + k
    common.check_writable(common.output_dir(out_dir), "exp2a")  # before the teaching data is built
    net, net_path = hl.load_network(network)
    data = data if data is not None else hl.teaching_data()
    st = _setup(net, network, data, scaling, iterations=iterations, head_weight=head_weight, steps=steps,
                offset=offset, hold_gain=hold_gain)
    config = _config(st, dict(network=net_path, network_epoch=int(net.epoch), quick=quick, seed=seed,
                              n_place=n_place, n_swing=n_swing, teaching_trajectories=len(data["goal"]),
                              teaching_data=hl.data_source(data),
                              iterations=iterations, steps=steps, offset=offset, hold_gain=hold_gain,
                              head_weight=head_weight, gif=gif))
    written = hl.results(out_dir, "exp2a", config, t_start)  # status incomplete until the end
    rng = np.random.default_rng(seed + 2000)
    rows, timings, traces = [], [], {}
    gif_path = None
    place_err = []
    for k, (g, xy) in enumerate(place_draws(rng, st.starts, n_place)):
        row, res, frames = _place_trial(st, k, g, xy, seed + k, want_frames=gif and k == 0)
        place_err.append(row["error_m"])
        timings.append(res.timing())
        traces[f"place{k}_object"], traces[f"place{k}_joints"] = res.object_position, res.joints
        rows.append(row)
        if verbose:
            print(f"place {k}: goal {g:+.3f} obj ({xy[0]:.3f},{xy[1]:+.3f}) final ({row['final_x']:.3f},"
                  f"{row['final_y']:+.3f},{row['final_z']:.3f}) err {100 * row['error_m']:.2f} cm events "
                  f"{res.grasp_events} plan {timings[-1]['plan_mean_s'] * 1e3:.0f} ms", flush=True)
        if frames:
            snaps = [hl.Snapshot(P, o, g) for P, o in frames]
            gif_path = os.path.join(out_dir, "place_episode.gif")
            hw.render_frames(snaps, os.path.join(out_dir, "frames"), every=5, gif=gif_path, prefix="place")
    swing_err, swing_same = [], []
    s_lo, s_hi = st.starts.min(0), st.starts.max(0)
    for k in range(n_swing):
        xy = rng.uniform(s_lo, s_hi)
        row, res, closest = _swing_trial(st, k, xy, seed + 100 + k)
        timings.append(res.timing())
        swing_err.append(row["swing_nrmsd"])
        swing_same.append(row["swing_nrmsd_same_position"])
        traces[f"swing{k}_object"], traces[f"swing{k}_joints"] = res.object_position, res.joints
        traces[f"swing{k}_closest_teach"] = closest
        rows.append(row)
        if verbose:
            print(f"swing {k}: obj ({xy[0]:.3f},{xy[1]:+.3f}) NRMSD {row['swing_nrmsd']:.5f} (closest teach "
                  f"{row['closest_teach']}; vs the teacher at this position {row['swing_nrmsd_same_position']:.5f}) "
                  f"held {row['held_through_swing']} events {res.grasp_events}", flush=True)
    results = _summary(st, rows, timings, (place_err, swing_err, swing_same))
    traces_path = os.path.join(out_dir, "exp2a_traces.npz")
    np.savez_compressed(traces_path, **traces)
    hl.fill(written, rows, results, [f for f in (gif_path, traces_path) if f])
    hl.write_with_figure(written, lambda path: _plot(rows, traces, path, st.c), "exp2a.png")
    summary = dict(config, **results, gif=gif_path, wall_s=written.timing["total_seconds"])
    if verbose:
        print(f"2A: place NRMSD {summary['place_nrmsd']} (paper 0.10053), swing NRMSD {summary['swing_nrmsd']} "
              f"(paper 0.01514; teacher's floor {summary['swing_nrmsd_teacher_floor']}, vs the teacher at the same "
              f"positions {summary['swing_nrmsd_same_position']})")
    return summary


def _place_trial(st: _Setup, k: int, g: float, xy, pseed: int, want_frames: bool):
    """One grasp-place trial toward goal ``g`` with the object at ``xy``: (CSV row, loop
    result, frames or None)."""
    c = st.c
    w = hw.Humanoid(xy, g)
    frames = [] if want_frames else None
    t0 = time.time()
    res = hl.run_closed_loop(st.planner(pseed), w, g, st.lo, st.hi, steps=st.steps,
                             target_offset=st.off, hold_offset=st.hold, frames=frames)
    p = res.object_position[-1]
    gx, gy = c["goal_x"], g * c["goal_y_max"]
    err = float(np.hypot(p[0] - gx, p[1] - gy))
    timing = res.timing()
    on_platform = bool(c["platform_x"][0] <= p[0] <= c["platform_x"][1] and abs(p[1]) <= c["platform_half_y"]
                       and p[2] > c["platform_height"])
    row = {"kind": "place", "trial": k, "goal": g, "object_x": xy[0], "object_y": xy[1],
           "nearest_teach_goal": float(np.nanmin(np.abs(st.goals_t - g))),
           "nearest_teach_start_m": float(np.min(np.linalg.norm(st.starts - xy, axis=1))),
           "final_x": p[0], "final_y": p[1], "final_z": p[2], "goal_px": gx, "goal_py": gy,
           "error_m": err, "error_y_m": float(abs(p[1] - gy)), "on_platform": on_platform,
           "teacher_error_m": float(hw.teach(xy, g)["place_error"]),
           "grasp_events": str(res.grasp_events), "stopped_at": res.stopped_at,
           "distal_step": res.distal_step[-1] if res.distal_step else None,
           "plan_mean_s": timing["plan_mean_s"], "physics_mean_s": timing["physics_mean_s"],
           "wall_s": time.time() - t0}
    return row, res, frames


def _swing_trial(st: _Setup, k: int, xy, pseed: int):
    """One grasp-swing trial with the object at ``xy``: (CSV row, loop result, the closest
    teaching trajectory)."""
    w = hw.Humanoid(xy, "swing")
    t0 = time.time()
    res = hl.run_closed_loop(st.planner(pseed), w, "swing", st.lo, st.hi,
                             steps=st.steps, target_offset=st.off, hold_offset=st.hold, settle_steps=0)
    timing = res.timing()
    teacher = hw.teach(xy, "swing")["raw"]
    if len(res.joints) >= SWING_ROWS[1]:
        e, j = swing_nrmsd(res.joints, st.raw[st.swing_idx], st.dmin, st.dmax)
        j = int(st.swing_idx[j])
        e_same, _ = swing_nrmsd(res.joints, teacher[None], st.dmin, st.dmax)
    else:
        e, j, e_same = float("nan"), -1, float("nan")
    held = bool(res.grasped[SWING_ROWS[0]:].all()) if len(res.grasped) > SWING_ROWS[0] else False
    z = res.object_position[:, 2]
    row = {"kind": "swing", "trial": k, "goal": None, "object_x": xy[0], "object_y": xy[1],
           "nearest_teach_goal": None,
           "nearest_teach_start_m": float(np.min(np.linalg.norm(st.starts - xy, axis=1))),
           "final_x": res.object_position[-1, 0], "final_y": res.object_position[-1, 1],
           "final_z": res.object_position[-1, 2], "swing_nrmsd": e, "closest_teach": j,
           "swing_nrmsd_same_position": e_same,
           "held_through_swing": held,
           "object_z_pp_swing": float(z[SWING_ROWS[0]:].max() - z[SWING_ROWS[0]:].min()) if len(z) > SWING_ROWS[0] else None,
           "grasp_events": str(res.grasp_events), "stopped_at": res.stopped_at,
           "plan_mean_s": timing["plan_mean_s"], "physics_mean_s": timing["physics_mean_s"],
           "wall_s": time.time() - t0}
    return row, res, st.raw[j] if j >= 0 else np.zeros((0,))


def _config(st: _Setup, run_config: dict) -> dict:
    """exp2a.json's config: the run's arguments and the settings derived from the network and
    the teaching data (scaling, squeeze offset)."""
    return dict(run_config, scaling={"lo": st.lo.tolist(), "hi": st.hi.tolist()}, window=100, lr=0.1,
                squeeze_offset=st.off.tolist() if st.off is not None else None)


def _summary(st: _Setup, rows, timings, errors) -> dict:
    """exp2a.json's summary: the place and swing NRMSDs, their context and the step timings."""
    place_err, swing_err, swing_same = errors
    goal_range_m = (np.nanmax(st.goals_t) - np.nanmin(st.goals_t)) * st.c["goal_y_max"]
    plan = np.array([t["plan_mean_s"] for t in timings]) if timings else np.array([np.nan])
    phys = np.array([t["physics_mean_s"] for t in timings]) if timings else np.array([np.nan])
    return {
        "place_nrmsd": float(np.sqrt(np.mean(np.square(place_err))) / goal_range_m) if place_err else None,
        "place_rms_error_m": float(np.sqrt(np.mean(np.square(place_err)))) if place_err else None,
        "goal_range_m": float(goal_range_m),
        "place_on_platform": int(sum(r["on_platform"] for r in rows if r["kind"] == "place")),
        "swing_nrmsd": float(np.mean(swing_err)) if swing_err else None,
        "swing_nrmsd_each": swing_err,
        # Context for the metric: the same NRMSD against the teacher's own trajectory for the
        # trial's object position, and the teacher's floor under the closest-teaching-trajectory
        # metric (each teaching swing against the closest *other* one: what a perfect copy of
        # the teacher scores at an untrained position).
        "swing_nrmsd_same_position": float(np.mean(swing_same)) if swing_same else None,
        "swing_nrmsd_teacher_floor": swing_floor(st.raw[st.swing_idx], st.dmin, st.dmax),
        "step_timing": {"plan_mean_s": float(plan.mean()), "physics_mean_s": float(phys.mean()),
                   "plan_max_s": float(max(t["plan_max_s"] for t in timings)) if timings else None,
                   "physics_max_s": float(max(t["physics_max_s"] for t in timings)) if timings else None,
                   "period_s": hw.CONTROL_PERIOD},
        "paper": {"place_nrmsd": 0.10053, "swing_nrmsd": 0.01514},
    }


def realtime_run(network=None, out_dir: str = "results/exp2a", goal=0.3, object_xy=(0.3, 0.0),
                 seed: int = 0, margin: float = 0.8, max_iterations: int = 100, data=None,
                 scaling: Optional[dict] = None, verbose: bool = True, quick: bool = False) -> dict:
    """One grasp-place episode paced to the wall clock: the iterations per step are calibrated so
    that planning + physics fit into ``margin`` x the control period (at most ``max_iterations``),
    then the loop sleeps the rest of each period. Returns the calibration, the timing and the
    placement error."""

    started = time.perf_counter()
    common.check_writable(common.output_dir(out_dir), "exp2a_realtime")  # before the data is built
    net, net_path = hl.load_network(network)
    data = data if data is not None else hl.teaching_data()
    sc = scaling or hl.scaling_for(network)
    lo, hi = (np.asarray(sc["lo"]), np.asarray(sc["hi"])) if sc else (np.asarray(data["lo"]), np.asarray(data["hi"]))
    config = dict(network=net_path, network_epoch=int(net.epoch), goal=goal, quick=quick,
                  object_xy=list(object_xy), seed=seed, margin=margin, max_iterations=max_iterations, steps=99,
                  scaling={"lo": lo.tolist(), "hi": hi.tolist()}, teaching_data=hl.data_source(data))
    written = hl.results(out_dir, "exp2a_realtime", config, started)  # incomplete until the end
    cal = hl.calibrate_iterations(net, lambda: hw.Humanoid(object_xy, goal), lo, hi,
                                  max_iterations=max_iterations, margin=margin, goal=goal)
    w = hw.Humanoid(object_xy, goal)
    t0 = time.time()
    # The calibrated count, with the period (less a physics allowance) as a per-call guard.
    budget = margin * hw.CONTROL_PERIOD - 0.01
    res = hl.run_closed_loop(_planner(net, cal["iterations"], seed), w, goal, lo, hi, steps=99,
                             target_offset=hl.squeeze_offset_from_data(data), realtime=True,
                             time_budget=budget)
    c = hw.constants()
    p = res.object_position[-1]
    out = {"calibration": cal, "step_timing": res.timing(), "wall_s": time.time() - t0, "goal": goal,
           "object_xy": list(object_xy),
           "error_m": float(np.hypot(p[0] - c["goal_x"], p[1] - goal * c["goal_y_max"])),
           "grasp_events": res.grasp_events}
    hl.fill(written, [], {k: v for k, v in out.items() if k not in config})
    written.finish()
    if verbose:
        t = out["step_timing"]
        print(f"real time: {cal['iterations']} iterations/step; plan {1e3 * t['plan_mean_s']:.1f} ms "
              f"(max {1e3 * t['plan_max_s']:.1f}), physics {1e3 * t['physics_mean_s']:.1f} ms "
              f"(max {1e3 * t['physics_max_s']:.1f}), within period {100 * t['fraction_within_period']:.0f}%, "
              f"episode wall {out['wall_s']:.1f} s, error {100 * out['error_m']:.1f} cm")
    return out


def main(argv=None):
    import argparse

    from tglean_rs.cli import nonnegative_int, positive_int, seed_int

    ap = argparse.ArgumentParser(prog="tglean exp2a", description="Experiment 2A on the simulated humanoid")
    ap.add_argument("--network", default=None, help="checkpoint (default: the shipped network)")
    ap.add_argument("--scaling", default=None,
                    help="the network's scaling.json (default: the one beside the checkpoint, the "
                         "shipped one for the shipped network, else the teaching data's)")
    ap.add_argument("--out", default="results/exp2a")
    ap.add_argument("--n-place", type=positive_int, default=None, help="default 10 (--quick: 1)")
    ap.add_argument("--n-swing", type=positive_int, default=None, help="default 3 (--quick: 1)")
    ap.add_argument("--seed", type=seed_int, default=0)
    ap.add_argument("--iterations", type=positive_int, default=None, help="default 100 (--quick: 20)")
    ap.add_argument("--steps", type=positive_int, default=99)
    ap.add_argument("--no-offset", action="store_true")
    ap.add_argument("--hold-gain", type=float, default=0.0,
                    help="extra squeeze while grasped: this many times the squeeze offset")
    ap.add_argument("--head-weight", type=float, default=1.0,
                    help="weight of the two head angles' reconstruction error against 1 for each "
                         "joint (Planner dim_weights; 1 = the spec's objective)")
    ap.add_argument("--no-gif", action="store_true")
    ap.add_argument("--quick", action="store_true",
                    help="1 place + 1 swing, 20 iterations, a teaching set of 12 place + 8 swing (seconds); "
                         "options given explicitly are kept")
    ap.add_argument("--realtime", action="store_true", help="also one wall-clock-paced episode")
    a = ap.parse_args(argv)
    sizes = dict(n_place=1, n_swing=1, iterations=20) if a.quick else dict(n_place=10, n_swing=3, iterations=100)
    for k, v in sizes.items():
        if getattr(a, k) is None:
            setattr(a, k, v)
    data = None
    if a.quick:  # the full teaching set takes about a minute to regenerate: a small one will do
        data = hw.dataset(seed=0, n_place=QUICK_TEACHING[0], n_swing=QUICK_TEACHING[1])
        data["source"] = f"regenerated (seed 0, {QUICK_TEACHING[0]} place + {QUICK_TEACHING[1]} swing: --quick)"
    scaling = hl.scaling_for(a.network, a.scaling)  # a bad --scaling is found before any episode
    if a.realtime:
        realtime_run(a.network, a.out, seed=a.seed, data=data, scaling=scaling, quick=a.quick)
    run(a.network, a.out, n_place=a.n_place, n_swing=a.n_swing, seed=a.seed, iterations=a.iterations,
        steps=a.steps, offset=not a.no_offset, scaling=scaling, hold_gain=a.hold_gain, head_weight=a.head_weight,
        gif=not a.no_gif, quick=a.quick, data=data)


if __name__ == "__main__":
    main()
