"""Experiment 2's world: a simulated humanoid upper body (rapier3d), paper Sec. 4.2.

The physics, the grasp rule, the head's tracking controller, the scripted IK teacher and the
dataset generator are in Rust (``rust/world/humanoid/``); this module is a thin Python face and
a matplotlib renderer.

- Control period 0.1 s (10 Hz), 10 physics substeps of 10 ms each; targets ramp over a step.
- Teaching sequences: 100 rows (10 s); 20 raw dims per row:
  0-13 joint angles (hip yaw, hip pitch, left arm x6, right arm x6), 14-15 head pan/tilt,
  16 g_alpha (place position along the platform in [-1, 1]; 0 for swing), 17-18 one-hot
  (place, swing), 19 distal marker. Dims 0-15 are scaled per dim into [-1, 1] (inside the
  softmax range [-1.25, 1.25]) with ``lo``/``hi`` returned by :func:`dataset`; 16-19 are raw.
"""

from __future__ import annotations

import math
import os
from typing import Optional, Sequence, Union

import numpy as np

from tglean_rs import _core

CONTROL_PERIOD = 0.1
N_JOINTS = 14
Goal = Union[float, str, None]


def _goal_arg(goal: Goal) -> Optional[float]:
    if goal is None or (isinstance(goal, str) and goal == "swing"):
        return None
    if isinstance(goal, (str, bool, np.bool_)):
        raise ValueError(f"goal must be a float in [-1, 1] (place) or 'swing', got {goal!r}")
    return float(goal)


def constants() -> dict:
    """Geometry and timing constants of the world (``seq_len``, ``swing_rows``: the teacher's
    swinging rows [start, end), the workspace, platform, object, joints, home posture ...)."""
    return _core.humanoid_constants()


#: ``Humanoid.reset``'s default goal: the current scene's (None already means a swing).
KEEP = object()


class Humanoid:
    """The simulated robot and scene.

    ``reset(object_xy, goal)`` places the cylinder's centre at ``object_xy`` (metres, inside the
    36 x 31 cm workspace) with ``goal`` = g_alpha in [-1, 1] (grasp-place) or ``"swing"``;
    ``step(targets)`` sends 14 joint targets (radians) for one 0.1 s control step;
    ``observe()`` returns a dict with ``joints`` (14), ``head`` (2: pan, tilt),
    ``object_position`` (3), ``object_quaternion`` (4, xyzw), ``object_speed``, ``grasped``.
    Bad input (wrong count, NaN, object outside the workspace) raises a ``ValueError`` subclass.
    """

    control_period = CONTROL_PERIOD

    def __init__(self, object_xy: Sequence[float] = (0.3, 0.0), goal: Goal = 0.0,
                 tracking_noise: float = 0.0, noise_seed: int = 0):
        # as given: the bindings check them (a bool, 1.7 or "3" is a TypeError; float() and
        # int() here would take True as 1 and 1.7 as 1)
        self.tracking_noise, self.noise_seed = tracking_noise, noise_seed
        self._world = None
        self.object_xy, self.goal = tuple(object_xy), goal
        self.reset(object_xy, goal)

    def reset(self, object_xy: Optional[Sequence[float]] = None, goal=KEEP) -> dict:
        """A fresh scene: the object at ``object_xy``, the task ``goal`` (a place position,
        ``"swing"``, or None for a swing as elsewhere); each left out: the current scene's.
        Returns the observation."""
        xy = tuple(self.object_xy if object_xy is None else object_xy)
        goal = self.goal if goal is KEEP else goal
        self._world = _core.HumanoidWorld(xy, _goal_arg(goal), self.tracking_noise, self.noise_seed)
        self.object_xy, self.goal = xy, goal  # a refused scene leaves the current one
        return self.observe()

    def step(self, targets: Sequence[float]) -> dict:
        """One 0.1 s control step toward the 14 joint targets (radians, clamped to the joint
        limits); returns :meth:`observe`'s dict."""
        t = _core._real_array(targets, "targets")
        if t.ndim != 1:
            raise _core.ShapeError(f"targets: expected a 1-D array of {N_JOINTS} joint targets, got shape {t.shape}")
        self._world.step(t.tolist())
        return self.observe()

    def observe(self) -> dict:
        """``joints`` (14), ``head`` (pan, tilt), ``object_position`` (3), ``object_quaternion``
        (4, xyzw), ``object_speed``, ``grasped``."""
        return self._world.observe()

    def link_poses(self) -> np.ndarray:
        """(16, 7): each link's world position and quaternion (xyzw)."""
        return self._world.link_poses()

    def joint_angles(self) -> np.ndarray:
        """All 16 measured joint angles now (radians): the 14 commanded joints, then head pan
        and tilt."""
        return self._world.joint_angles()

    @property
    def steps(self) -> int:
        """Control steps since the last reset."""
        return self._world.steps

    def grasp_events(self):
        """(control step, grasped) at each change of the grasp."""
        return self._world.grasp_events()

    def diagnostics(self):
        """(worst hand penetration, worst surface penetration), metres."""
        return self._world.diagnostics()


def dataset(seed: int = 0, n_place: int = 120, n_swing: int = 80, threads: int = 2,
            tracking_noise: float = 0.0) -> dict:
    """Generates the teaching data (deterministic from ``seed``).

    Returns a dict: ``raw`` and ``scaled`` (n, 100, 20); ``lo``/``hi`` (20) of the scaling;
    ``targets`` (n, 99, 14) motor targets the teacher sent; ``object_path`` (n, 100, 3);
    ``object_start`` (n, 2); ``goal`` (g_alpha or None for swing); ``success``, ``reason``,
    ``place_error``, ``distal_step`` per trajectory; ``report`` (text), ``place_rate``,
    ``swing_rate``.
    """
    return _core.humanoid_dataset(seed, n_place, n_swing, threads, tracking_noise)


def teach(object_xy: Sequence[float], goal: Goal) -> dict:
    """The scripted teacher's trajectory for this object position and goal (g_alpha in [-1, 1]
    or ``"swing"``), as one row of :func:`dataset` would hold it: ``raw`` (100, 20),
    ``targets`` (99, 14), ``object_path`` (100, 3), ``success``, ``reason``, ``place_error``
    (metres; NaN for a swing), ``distal_step``. Deterministic."""
    return _core.humanoid_teach(list(object_xy), _goal_arg(goal))


def _bounds(name: str, lo, hi):
    """``lo``, ``hi`` as float arrays, every hi above its lo (else a ValueError naming ``name``)."""
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    if not np.all(hi > lo):
        raise ValueError(f"{name}: every hi must be above its lo (lo {lo.tolist()}, hi {hi.tolist()})")
    return lo, hi


def scale(raw: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Raw rows -> scaled rows (dims 0-15 affine per dim, 16-19 unchanged)."""
    lo, hi = _bounds("scale", lo, hi)
    return -1.0 + 2.0 * (np.asarray(raw, dtype=np.float64) - lo) / (hi - lo)


def unscale(scaled: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Scaled rows -> raw rows (e.g. a predicted row -> joint targets = ``[..., :14]``)."""
    lo, hi = _bounds("unscale", lo, hi)
    return lo + (np.asarray(scaled, dtype=np.float64) + 1.0) * 0.5 * (hi - lo)


def replay(data: dict, index: int):
    """Replays trajectory ``index`` of a :func:`dataset` result in a fresh world by sending
    the recorded motor targets; yields the world after the reset and after every step."""
    goal = data["goal"][index]
    h = Humanoid(data["object_start"][index], "swing" if goal is None else goal)
    yield h
    for tgt in data["targets"][index]:
        h.step(tgt)
        yield h


# ---------------------------------------------------------------- rendering (matplotlib)

def _rot(q):
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _box_faces(center, R, half):
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    v = center + (signs * half) @ R.T
    idx = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]
    return [v[i] for i in idx]


def draw(ax, world: Humanoid, title: str = "") -> None:
    """Draws the scene and robot of ``world`` into a 3D axes."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    c = constants()
    ax.cla()
    tx, ty = c["table_x"], c["table_half_y"]
    table = [[tx[0], -ty, 0], [tx[1], -ty, 0], [tx[1], ty, 0], [tx[0], ty, 0]]
    ax.add_collection3d(Poly3DCollection([table], facecolor="#d9c7a3", edgecolor="#8a7a5a", alpha=0.5))
    wx, wy = c["workspace_x"], c["workspace_y"]
    ws = [[wx[0], wy[0], 0.001], [wx[1], wy[0], 0.001], [wx[1], wy[1], 0.001], [wx[0], wy[1], 0.001], [wx[0], wy[0], 0.001]]
    ws = np.array(ws)
    ax.plot(ws[:, 0], ws[:, 1], ws[:, 2], "--", color="gray", lw=0.8)
    px, ph, phy = c["platform_x"], c["platform_height"], c["platform_half_y"]
    pc = np.array([(px[0] + px[1]) / 2, 0.0, ph / 2])
    ax.add_collection3d(Poly3DCollection(_box_faces(pc, np.eye(3), np.array([(px[1] - px[0]) / 2, phy, ph / 2])),
                                         facecolor="#7fa7d9", edgecolor="#3d5f8a", alpha=0.6))
    if world.goal not in (None, "swing"):
        gy = float(world.goal) * c["goal_y_max"]
        ax.scatter([c["goal_x"]], [gy], [ph + 0.002], marker="x", color="green", s=60)
    # object (cylinder as a surface)
    o = world.observe()
    R = _rot(o["object_quaternion"])
    r, hh = c["object_radius"], c["object_half_height"]
    th = np.linspace(0, 2 * math.pi, 24)
    for zz in np.linspace(-hh, hh, 5):
        ring = np.stack([r * np.cos(th), r * np.sin(th), np.full_like(th, zz)], 1) @ R.T + o["object_position"]
        ax.plot(ring[:, 0], ring[:, 1], ring[:, 2], color="red", lw=1.2)
    for k in range(0, 24, 4):
        seg = np.array([[r * math.cos(th[k]), r * math.sin(th[k]), -hh], [r * math.cos(th[k]), r * math.sin(th[k]), hh]]) @ R.T + o["object_position"]
        ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color="red", lw=1.2)
    # robot: lines joint -> child joint, hand boxes, head
    poses = world.link_poses()
    parents = c["joint_parents"]
    base = np.array(c["base"])
    pts = poses[:, :3]
    for i, p in enumerate(parents):
        a = base if p is None else pts[p]
        ax.plot([a[0], pts[i][0]], [a[1], pts[i][1]], [a[2], pts[i][2]], color="#333333", lw=3)
    names = c["joint_names"]
    # torso: base to shoulders
    for i, n in enumerate(names):
        if n.endswith("wrist_pitch"):
            Rh = _rot(poses[i, 3:])
            centre = pts[i] + Rh @ np.array([0, 0, -c["hand_offset"]])
            ax.add_collection3d(Poly3DCollection(_box_faces(centre, Rh, np.array(c["hand_half"])),
                                                 facecolor="#f2b880", edgecolor="#7a5230", alpha=0.9))
        if n == "head_tilt":
            Rh = _rot(poses[i, 3:])
            ax.scatter([pts[i][0]], [pts[i][1]], [pts[i][2]], s=300, color="#888888")
            look = pts[i] + Rh @ np.array([0.15, 0, 0])
            ax.plot([pts[i][0], look[0]], [pts[i][1], look[1]], [pts[i][2], look[2]], color="orange", lw=1)
    sh = [pts[names.index("l_shoulder_pitch")], pts[names.index("r_shoulder_pitch")]]
    ax.plot([sh[0][0], sh[1][0]], [sh[0][1], sh[1][1]], [sh[0][2], sh[1][2]], color="#333333", lw=5)
    ax.set_xlim(-0.2, 0.7)
    ax.set_ylim(-0.45, 0.45)
    ax.set_zlim(-0.05, 0.65)
    try:
        ax.set_box_aspect((0.9, 0.9, 0.7))
    except AttributeError:  # very old matplotlib
        pass
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")
    ax.view_init(elev=22, azim=-60)
    ax.set_title(title + ("  [grasped]" if o["grasped"] else ""))


def render_frames(frames, out_dir: str, every: int = 5, gif: Optional[str] = None,
                  prefix: str = "frame") -> list:
    """Renders worlds from an iterable (e.g. :func:`replay`) to PNGs every ``every`` steps and
    optionally a GIF (Pillow). Returns the PNG paths."""
    from tglean_rs._extras import pyplot, require

    if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
        raise ValueError(f"render_frames: every = {every!r} must be a whole number >= 1")
    plt = pyplot()

    os.makedirs(out_dir, exist_ok=True)
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(111, projection="3d")
    paths = []
    for k, w in enumerate(frames):
        if k % every:
            continue
        draw(ax, w, f"t = {k * CONTROL_PERIOD:.1f} s")
        p = os.path.join(out_dir, f"{prefix}_{k:03d}.png")
        fig.savefig(p, dpi=80)
        paths.append(p)
    plt.close(fig)
    if gif and not paths:
        raise ValueError("render_frames: no frames to write to the GIF (frames was empty)")
    if gif:
        Image = require("PIL.Image")

        imgs = [Image.open(p).convert("P", palette=Image.ADAPTIVE) for p in paths]
        imgs[0].save(gif, save_all=True, append_images=imgs[1:], duration=int(1000 * CONTROL_PERIOD * every), loop=0)
    return paths


if __name__ == "__main__":  # python -m tglean_rs.worlds.humanoid OUT_DIR
    import sys

    out = sys.argv[1] if len(sys.argv) > 1 else "humanoid_frames"
    d = dataset(seed=0, n_place=1, n_swing=1)
    print(d["report"])
    render_frames(replay(d, 0), out, every=5, gif=os.path.join(out, "place.gif"), prefix="place")
    render_frames(replay(d, 1), out, every=5, gif=os.path.join(out, "swing.gif"), prefix="swing")
