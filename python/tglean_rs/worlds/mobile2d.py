"""The 2D mobile agent world of Experiment 1 (paper Sec. 4.1) and its teaching data.

- :class:`Mobile2D`: the rapier2d world (workspace [0, 1]^2, obstacle 0.35 < x < 0.65,
  0.475 < y < 0.525, the agent a kinematic ball). ``step(target=(x, y))`` moves straight toward a
  commanded next position (plan following); ``step(heading=h, speed=v)`` moves with a heading
  (0 = +y) and a speed; ``step_goto`` is the teacher's PI controller.
- :func:`dataset`: a named dataset (``a``, ``ar``, ``lr``, ``lr2``, ``lr4``, ``lr8``, ``gi_reach``,
  ``gi_cycle``, ``gi_composite``, ``gi_composite_long``) as a float64 array (sequences, steps, 5) with dims
  (bearing, distance, goal x, goal category, distal marker).
- :func:`to_polar` / :func:`from_polar`: positions <-> exteroception (bearing, distance) relative
  to the reference point (0, 0.5).
- :func:`plot_trajectories`: workspace, obstacle, goal line and trajectories to a PNG.
"""

from __future__ import annotations

from typing import Optional, Sequence, Tuple

import numpy as np

from tglean_rs import _core

__all__ = [
    "Mobile2D",
    "DATASET_NAMES",
    "REFERENCE",
    "OBSTACLE",
    "BEARING",
    "DISTANCE",
    "GOAL_X",
    "CATEGORY",
    "MARKER",
    "dataset",
    "to_polar",
    "from_polar",
    "plot_trajectories",
]

#: The exteroception reference point.
REFERENCE = (0.0, 0.5)
#: The obstacle box as (x_min, y_min, width, height).
OBSTACLE = (0.35, 0.475, 0.3, 0.05)
#: The raw dims of a row of Experiment 1's data and plans (spec/planning.md, "Targets and masks"):
#: exteroception (bearing, distance), the goal (x, category: +1 reach, 0 cw, -1 ccw) and the
#: distal marker, which is never a target.
BEARING, DISTANCE, GOAL_X, CATEGORY, MARKER = range(5)
#: Names of every dataset :func:`dataset` knows.
DATASET_NAMES: Tuple[str, ...] = tuple(_core.mobile2d_dataset_names())


class Mobile2D(_core.Mobile2D):
    """The rapier2d world of Experiment 1, with a single ``step`` entry point."""

    def step(
        self,
        target: Optional[Sequence[float]] = None,
        *,
        heading: Optional[float] = None,
        speed: Optional[float] = None,
        max_step: float = 0.025,
    ) -> np.ndarray:
        """One step: toward ``target`` (x, y) by at most ``max_step``, or with ``heading`` and
        ``speed``. Returns the new observation (bearing, distance)."""
        if target is not None:
            if heading is not None or speed is not None:
                raise ValueError("give either target or heading/speed, not both")
            xy = list(target)
            if len(xy) != 2:
                raise ValueError(f"target must be (x, y), got {len(xy)} values")
            return self.step_toward(xy[0], xy[1], max_step)  # the binding checks each number
        if heading is None or speed is None:
            raise ValueError("give a target (x, y), or both heading and speed")
        return self.step_heading(heading, speed)


def dataset(name: str, seed: int = 0) -> np.ndarray:
    """The named dataset, (sequences, steps, 5) float64. The training sets (a, ar, lr, lr2,
    lr4, lr8) do not depend on ``seed``; the goal-inference sets (gi_*) do."""
    if seed < 0:
        raise ValueError(f"seed must be non-negative, got {seed}")
    return _core.mobile2d_dataset(name, seed)


def to_polar(xy: np.ndarray) -> np.ndarray:
    """Positions (..., 2) -> (bearing, distance) (..., 2) relative to (0, 0.5)."""
    xy = np.asarray(xy, dtype=np.float64)
    dx, dy = xy[..., 0] - REFERENCE[0], xy[..., 1] - REFERENCE[1]
    return np.stack([np.arctan2(dy, dx), np.hypot(dx, dy)], axis=-1)


def from_polar(obs: np.ndarray) -> np.ndarray:
    """(bearing, distance) (..., 2) -> positions (..., 2)."""
    obs = np.asarray(obs, dtype=np.float64)
    theta, delta = obs[..., 0], obs[..., 1]
    return np.stack(
        [REFERENCE[0] + delta * np.cos(theta), REFERENCE[1] + delta * np.sin(theta)], axis=-1
    )


_CATEGORY_COLOURS = {1.0: "tab:blue", 0.0: "tab:red", -1.0: "tab:green"}


def plot_trajectories(
    data: np.ndarray, path: str, title: str = "", dots: bool = True
) -> None:
    """Draws the workspace, the obstacle, the goal line and every sequence of ``data``
    ((sequences, steps, >= 2) exteroception rows) to the PNG ``path``; colour by goal category
    (blue reach, red clockwise, green counter-clockwise) when the rows have the goal dims."""
    from tglean_rs._extras import pyplot

    plt = pyplot()
    from matplotlib.patches import Rectangle

    data = np.asarray(data, dtype=np.float64)
    if data.ndim != 3 or data.shape[2] < 2:
        raise ValueError(f"data must be (sequences, steps, >= 2), got {data.shape}")
    fig, ax = plt.subplots(figsize=(5, 5), dpi=100)
    ax.add_patch(Rectangle(OBSTACLE[:2], OBSTACLE[2], OBSTACLE[3], color="0.4"))
    ax.plot([0.2, 0.8], [0.9, 0.9], color="orange", lw=2, label="goal line")
    ax.plot(*REFERENCE, marker="x", color="k")
    for seq in data:
        xy = from_polar(seq[:, :2])
        colour = _CATEGORY_COLOURS.get(float(seq[0, 3]), "k") if data.shape[2] >= 4 else "k"
        ax.plot(xy[:, 0], xy[:, 1], "-", color=colour, lw=1)
        if dots:
            ax.plot(xy[:, 0], xy[:, 1], ".", color=colour, ms=2)
        if data.shape[2] >= 5 and seq[:, 4].max() > 0:
            t = int(np.argmax(seq[:, 4]))
            ax.plot(xy[t, 0], xy[t, 1], "o", mfc="none", color=colour, ms=5)
    ax.plot(0.5, 0.1, "k^", ms=7)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    if title:
        ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
