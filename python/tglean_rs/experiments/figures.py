"""Matplotlib figures of Experiment 1 in the spirit of the paper's Figs. 8, 10, 12-14 and 17.

Every function writes a PNG (``path``) or, with ``path=None``, returns the figure (the
animations render frames this way).
"""

from __future__ import annotations

from typing import Dict, List, Optional, Sequence

import numpy as np

from tglean_rs._extras import pyplot
from tglean_rs.worlds.mobile2d import BEARING, DISTANCE, MARKER, OBSTACLE, from_polar


_plt = pyplot


CAT_NAMES = ("reach", "cw", "ccw")
CAT_COLOURS = {"reach": "tab:blue", "cw": "tab:red", "ccw": "tab:green", None: "k"}
LAYER_COLOURS = ("#9ecae1", "#4292c6", "#08306b")  # darker = higher layer


def _workspace(ax, title: str = "") -> None:
    from matplotlib.patches import Rectangle

    ax.add_patch(Rectangle(OBSTACLE[:2], OBSTACLE[2], OBSTACLE[3], color="0.45", zorder=1))
    ax.plot([0.2, 0.8], [0.9, 0.9], color="orange", lw=1.5, zorder=1)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_aspect("equal")
    ax.set_xticks([0, 0.5, 1])
    ax.set_yticks([0, 0.5, 1])
    if title:
        ax.set_title(title, fontsize=9)


def _agent(ax, positions: np.ndarray) -> None:
    """The agent as a triangle pointing along its last move."""
    p = positions[-1]
    if len(positions) >= 2 and np.linalg.norm(positions[-1] - positions[-2]) > 1e-9:
        d = positions[-1] - positions[-2]
        ang = np.degrees(np.arctan2(d[1], d[0])) - 90.0
    else:
        ang = 0.0
    ax.plot(p[0], p[1], marker=(3, 0, ang), color="k", ms=9, zorder=5)


def _goal_bars(ax, goal_x: float, probs: Optional[np.ndarray]) -> None:
    """The expected-goal inset: a horizontal bar for goal x on [0, 1] and three vertical bars
    (reach, cw, ccw) whose heights are the category confidences."""
    ax.set_xlim(0, 4.4)
    ax.set_ylim(0, 1.05)
    ax.axis("off")
    ax.add_patch(_rect((0, 0.35), 1.6, 0.3, "0.85"))
    if np.isfinite(goal_x):
        ax.add_patch(_rect((0, 0.35), 1.6 * float(np.clip(goal_x, 0, 1)), 0.3, "tab:orange"))
        ax.text(0.8, 0.72, f"x={goal_x:.3f}", ha="center", fontsize=6)
    if probs is not None:
        for i, (name, p) in enumerate(zip(CAT_NAMES, probs)):
            x0 = 2.0 + 0.8 * i
            ax.add_patch(_rect((x0, 0), 0.6, 1.0, "0.9"))
            ax.add_patch(_rect((x0, 0), 0.6, float(p), CAT_COLOURS[name]))
            ax.text(x0 + 0.3, -0.18, name, ha="center", fontsize=5)


def _rect(xy, w, h, colour):
    from matplotlib.patches import Rectangle

    return Rectangle(xy, w, h, color=colour)


def window_positions(result) -> np.ndarray:
    """Decoded positions of every window row of a step's best plan, (W, 2)."""
    return from_polar(np.asarray(result.plan)[:, :2])


def episode_frame(positions: np.ndarray, results: Sequence, step: int, goal: Optional[Sequence[float]],
                  title: str = "", observed_only: bool = False, path: Optional[str] = None):
    """The paper's Fig. 10 view of an episode at call ``step`` (0-based): workspace with plan,
    history, agent, goal, distal step and the expected-goal bars; plan and observations over
    time; evidence/expected free energy and Z information per layer over time.

    ``positions`` (calls + 1, 2) are the agent's positions; ``results`` the StepResults.
    ``observed_only`` (goal inference) labels the plan as the anticipated trajectory."""
    plt = _plt()
    r = results[step]
    fig = plt.figure(figsize=(12, 4.4), dpi=90)
    gs = fig.add_gridspec(2, 3, width_ratios=[1.25, 1, 1], height_ratios=[1, 1], hspace=0.45, wspace=0.25,
                          left=0.04, right=0.98, top=0.93, bottom=0.1)
    _frame_workspace(fig.add_subplot(gs[:, 0]), r, positions, step, goal, title, observed_only)
    _frame_signals(fig, gs, r, positions, results, step, goal, observed_only)
    _frame_energies(fig, gs, r, results, step)
    if path is None:
        return fig
    fig.savefig(path)
    plt.close(fig)
    return None


def _frame_workspace(ax, r, positions, step: int, goal, title: str, observed_only: bool) -> None:
    """Fig. 10's workspace: the plan (or anticipated path), the history, the agent, the goal,
    the distal step and the expected-goal bars."""
    W, t0, past = np.asarray(r.plan).shape[0], int(r.window_start), int(r.past)
    _workspace(ax, title or f"step {r.current}")
    wp = window_positions(r)
    cat = r.category
    colour = CAT_COLOURS.get(cat, "k")
    ax.plot(wp[past - 1:, 0], wp[past - 1:, 1], "-", color=colour, lw=1, zorder=2)
    ax.plot(wp[past:, 0], wp[past:, 1], ".", color=colour, ms=3, zorder=2,
            label="anticipated" if observed_only else "plan")
    hist = np.asarray(positions)[: step + 1]
    ax.plot(hist[:, 0], hist[:, 1], "-", color="0.3", lw=1.6, zorder=3, label="history")
    _agent(ax, hist)
    if goal is not None and float(goal[1]) == 1.0:
        ax.plot(goal[0], 0.9, "*", color="orange", ms=11, mec="k", zorder=4, label="goal")
    if r.distal_step is not None:
        ds = int(round(r.distal_step)) - 1 - t0  # distal_step is a 1-based global step
        if 0 <= ds < W:
            ax.plot(wp[ds, 0], wp[ds, 1], "o", mfc="none", mec="purple", ms=10, zorder=4)
        ax.text(0.98, 0.98, f"distal {r.distal_step:.1f}", ha="right", va="top",
                transform=ax.transAxes, fontsize=7)
    ax.text(0.02, 0.98, f"t={r.current}", ha="left", va="top", transform=ax.transAxes, fontsize=8)
    ax.legend(loc="upper left", fontsize=6, frameon=False, bbox_to_anchor=(0.0, 0.94))
    inset = ax.inset_axes([0.02, 0.03, 0.45, 0.14])
    _goal_bars(inset, r.goal_x, None if r.category_probs is None else np.asarray(r.category_probs))


def _frame_signals(fig, gs, r, positions, results, step: int, goal, observed_only: bool) -> None:
    """Fig. 10's middle column: the plan's window over time, and the observations with the goal
    (or the inferred goal) over time."""
    W, t0 = np.asarray(r.plan).shape[0], int(r.window_start)
    ts = np.arange(t0 + 1, t0 + W + 1)
    axp = fig.add_subplot(gs[0, 1])
    plan = np.asarray(r.plan)
    axp.plot(ts, plan[:, BEARING], color="tab:purple", lw=1, label="bearing")
    axp.plot(ts, plan[:, DISTANCE], color="tab:olive", lw=1, label="distance")
    axp.plot(ts, plan[:, MARKER], color="0.5", lw=0.8, label="distal marker")
    axp.axvline(r.current, color="k", lw=1.2)
    axp.set_title("anticipated window" if observed_only else "plan (window)", fontsize=8)
    axp.legend(fontsize=6, ncol=3, loc="upper right", frameon=False)
    axp.set_ylim(-1.3, 1.3)
    axo = fig.add_subplot(gs[1, 1])
    obs = np.array([from_polar_obs for from_polar_obs in _observations(positions, step)])
    tt = np.arange(1, len(obs) + 1)
    axo.plot(tt, obs[:, BEARING], ":", color="tab:purple", lw=1.2)
    axo.plot(tt, obs[:, DISTANCE], ":", color="tab:olive", lw=1.2)
    if goal is not None:
        axo.plot(tt, np.full(len(tt), goal[0]), ":", color="tab:orange", lw=1.2, label="goal x")
        axo.plot(tt, np.full(len(tt), goal[1]), ":", color="k", lw=1.2, label="category")
    else:
        gx = np.array([q.goal_x for q in results[: step + 1]])
        axo.plot(tt, gx, "-", color="tab:orange", lw=1, label="inferred goal x")
        cv = np.array([{"reach": 1.0, "cw": 0.0, "ccw": -1.0}.get(q.category, np.nan) for q in results[: step + 1]])
        axo.plot(tt, cv, "-", color="k", lw=1, label="inferred category")
    axo.axvline(r.current, color="k", lw=1.2)
    axo.set_xlim(1, max(ts[-1], len(results)))
    axp.set_xlim(axo.get_xlim())
    axo.set_ylim(-1.3, 1.3)
    axo.set_title("observed (dotted) and goal", fontsize=8)
    axo.legend(fontsize=6, ncol=2, loc="lower right", frameon=False)
    axo.set_xlabel("time step", fontsize=8)


def _frame_energies(fig, gs, r, results, step: int) -> None:
    """Fig. 10's right column: evidence and expected free energy, and the Z information per
    layer (mean KL[q || N(0, 1)] over the observed rows), over the calls."""
    n = len(results)
    allt = np.arange(1, n + 1)
    axf = fig.add_subplot(gs[0, 2])
    ev = np.array([q.evidence_fe for q in results])
    ex = np.array([q.expected_fe for q in results])
    axf.plot(allt[: step + 1], ev[: step + 1], color="#3f007d", lw=1.2, label="evidence FE")
    axf.plot(allt[: step + 1], ex[: step + 1], color="#74c476", lw=1.2, label="expected FE")
    axf.set_xlim(1, max(n, 2))
    top = np.nanmax(np.concatenate([ev, ex])) if n else 1.0
    axf.set_ylim(0, top * 1.05 + 1e-9)
    axf.axvline(r.current, color="k", lw=1.0)
    axf.legend(fontsize=6, frameon=False)
    axf.set_title("free energy", fontsize=8)
    axz = fig.add_subplot(gs[1, 2])
    zi = np.array([np.asarray(q.z_info)[:, : int(q.past)].mean(axis=1) for q in results])  # (calls, layers)
    for l in range(zi.shape[1]):
        axz.plot(allt[: step + 1], zi[: step + 1, l], color=LAYER_COLOURS[min(l, 2)], lw=1.2, label=f"layer {l + 1}")
    axz.set_xlim(1, max(n, 2))
    axz.set_ylim(0, np.nanmax(zi) * 1.05 + 1e-9)
    axz.axvline(r.current, color="k", lw=1.0)
    axz.legend(fontsize=6, frameon=False)
    axz.set_title("Z information (mean KL[q||N(0,1)] over observed rows)", fontsize=8)
    axz.set_xlabel("time step", fontsize=8)


def _observations(positions: np.ndarray, step: int) -> np.ndarray:
    from tglean_rs.worlds.mobile2d import to_polar

    return to_polar(np.asarray(positions)[: step + 1])


def generalisation(table: List[Dict], path: str) -> None:
    """Fig. 8: mean goal NRMSD and residual plan free energy vs the number of training goals,
    with the per-network spread."""
    plt = _plt()
    n = np.array([row["training_goals"] for row in table])
    order = np.argsort(n)
    fig, ax = plt.subplots(figsize=(5.5, 3.6), dpi=110)
    ax2 = ax.twinx()
    nr = np.array([row["nrmsd"] for row in table])[order]
    nrs = np.array([row.get("nrmsd_std_seeds", 0.0) for row in table])[order]
    fe = np.array([row["residual_fe"] for row in table])[order]
    fes = np.array([row.get("residual_fe_std_seeds", 0.0) for row in table])[order]
    ax.errorbar(n[order], nr, yerr=nrs, marker="o", color="tab:blue", capsize=3, label="goal NRMSD")
    ax2.errorbar(n[order], fe, yerr=fes, marker="s", color="tab:red", capsize=3, label="residual plan FE")
    ax.set_xscale("log")
    ax.minorticks_off()
    ax.set_xticks(n[order])
    ax.set_xticklabels([f"{int(k)}" for k in n[order]])
    ax.set_xlabel("training goals")
    ax.set_ylabel("NRMSD", color="tab:blue")
    ax2.set_ylabel("plan free energy", color="tab:red")
    ax.set_ylim(bottom=0)
    ax2.set_ylim(bottom=0)
    ax.set_title("Exp. 1A: generalisation vs training goals", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def inference_snapshots(positions: np.ndarray, results: Sequence, steps: Sequence[int], path: str,
                        title: str = "") -> None:
    """Figs. 12/13: the observed trajectory (grey) and the anticipated one (coloured dots by the
    inferred category) at several observation steps (0-based call indices)."""
    plt = _plt()
    k = len(steps)
    fig, axes = plt.subplots(1, k, figsize=(3.2 * k, 3.4), dpi=100)
    axes = np.atleast_1d(axes)
    for ax, s in zip(axes, steps):
        r = results[s]
        _workspace(ax)
        wp = window_positions(r)
        c = CAT_COLOURS.get(r.category, "k")
        ax.plot(wp[r.past:, 0], wp[r.past:, 1], ".", color=c, ms=3)
        h = np.asarray(positions)[: s + 1]
        ax.plot(h[:, 0], h[:, 1], "-", color="0.5", lw=2)
        _agent(ax, h)
        ax.text(0.98, 0.98, f"t={r.current}", ha="right", va="top", transform=ax.transAxes, fontsize=8)
        ax.text(0.02, 0.02, f"{r.category} ({r.category_confidence:.2f}) x={r.goal_x:.3f}",
                transform=ax.transAxes, fontsize=7)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def inference_timeline(results: Sequence, path: str, truth_cat: Optional[Sequence[str]] = None,
                       truth_x: Optional[Sequence[float]] = None, title: str = "") -> None:
    """Fig. 14's right panel and more: inferred category confidences, goal x and the free energy
    per observation step (true values dashed)."""
    plt = _plt()
    n = len(results)
    t = np.arange(1, n + 1)
    probs = np.array([np.asarray(r.category_probs) if r.category_probs is not None else np.full(3, np.nan)
                      for r in results])
    fig, axes = plt.subplots(3, 1, figsize=(7, 5.5), dpi=100, sharex=True)
    for i, name in enumerate(CAT_NAMES):
        axes[0].plot(t, probs[:, i], color=CAT_COLOURS[name], label=name)
    if truth_cat is not None:
        idx = np.array([CAT_NAMES.index(c) for c in truth_cat])
        axes[0].plot(t, 1.08 + 0.0 * t, "|", color="k", ms=0)
        for i, name in enumerate(CAT_NAMES):
            m = idx == i
            axes[0].fill_between(t, 1.02, 1.1, where=m, color=CAT_COLOURS[name], alpha=0.5, step="mid")
    axes[0].set_ylim(0, 1.12)
    axes[0].set_ylabel("category conf.")
    axes[0].legend(fontsize=7, ncol=3, frameon=False)
    axes[1].plot(t, [r.goal_x for r in results], color="tab:orange", label="inferred goal x")
    if truth_x is not None:
        axes[1].plot(t, truth_x, "--", color="k", lw=1, label="true goal x")
    axes[1].set_ylabel("goal x")
    axes[1].legend(fontsize=7, frameon=False)
    axes[2].plot(t, [r.free_energy for r in results], color="#3f007d", label="F (window)")
    axes[2].plot(t, [r.evidence_fe for r in results], color="#74c476", lw=0.8, label="evidence FE")
    axes[2].set_ylabel("free energy")
    axes[2].set_xlabel("observation step")
    axes[2].legend(fontsize=7, frameon=False)
    if title:
        axes[0].set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def short_path_probabilities(goals: Sequence[float], p_no: np.ndarray, p_ttm: np.ndarray, path: str,
                             err_no: Optional[np.ndarray] = None, err_ttm: Optional[np.ndarray] = None,
                             title: str = "") -> None:
    """Fig. 17: P(short plan) per test goal without and with TTM (mean over networks, with the
    spread over networks as error bars)."""
    plt = _plt()
    x = np.arange(len(goals))
    fig, ax = plt.subplots(figsize=(5.5, 3.4), dpi=110)
    ax.bar(x - 0.18, p_no, 0.36, yerr=err_no, capsize=3, color="0.6", label="without TTM")
    ax.bar(x + 0.18, p_ttm, 0.36, yerr=err_ttm, capsize=3, color="tab:blue", label="with TTM (k=0.1)")
    ax.axhline(0.5, color="k", ls=":", lw=1)
    ax.axhline(0.9, color="tab:blue", ls=":", lw=1)
    ax.set_xticks(x)
    ax.set_xticklabels([f"{i + 1}: x={g:.3f}" for i, g in enumerate(goals)], fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("P(short plan)")
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title("Exp. 1D: short-path probability" + (f" ({title})" if title else ""), fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plan_samples(plans: np.ndarray, short: np.ndarray, gx: float, path: str, n: int = 60, title: str = "") -> None:
    """Fig. 15 flavour: a few sampled plans, short (blue) and long (grey)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(3.6, 3.6), dpi=100)
    _workspace(ax, title)
    for k in range(min(n, len(plans))):
        xy = from_polar(plans[k][:, :2])
        ax.plot(xy[:, 0], xy[:, 1], "-", color="tab:blue" if short[k] else "0.6", lw=0.6, alpha=0.7)
    ax.plot(gx, 0.9, "*", color="orange", ms=11, mec="k")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
