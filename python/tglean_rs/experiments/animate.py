"""Animations of episodes: every call's Fig. 10 view as a frame, written as a GIF (Pillow) and,
when an ``ffmpeg`` is on PATH, also as an MP4."""

from __future__ import annotations

import io
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path
from typing import List, Optional, Sequence

import numpy as np

from tglean_rs._extras import require
from tglean_rs.experiments.figures import (
    CAT_COLOURS,
    CAT_NAMES,
    _plt,
    _workspace,
    episode_frame,
    window_positions,
)


def _to_image(fig):
    Image = require("PIL.Image")

    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    import matplotlib.pyplot as plt

    plt.close(fig)
    buf.seek(0)
    return Image.open(buf).convert("RGB")


def episode_frames(positions: np.ndarray, results: Sequence, goal: Optional[Sequence[float]],
                   title: str = "", every: int = 1, observed_only: bool = False,
                   scale: float = 0.6) -> List:
    """PIL images of the episode's calls (every ``every``-th, always the last)."""
    n = len(results)
    idx = list(range(0, n, max(1, every)))
    if idx[-1] != n - 1:
        idx.append(n - 1)
    frames = []
    for s in idx:
        fig = episode_frame(positions, results, s, goal, title=title, observed_only=observed_only)
        img = _to_image(fig)
        if scale != 1.0:
            img = img.resize((int(img.width * scale), int(img.height * scale)))
        frames.append(img)
    return frames


def fast_frames(positions: np.ndarray, results: Sequence, goal: Optional[Sequence[float]],
                title: str = "", every: int = 1, observed_only: bool = False) -> List:
    """Lighter frames for long animations: the workspace (plan or anticipated trajectory,
    history, agent, goal, distal step, expected goal) beside the free energies and the category
    confidence over time. One figure is drawn once and its artists updated per frame (about 20x
    faster than :func:`episode_frames`)."""
    Image = require("PIL.Image")
    plt = _plt()
    n = len(results)
    idx = list(range(0, n, max(1, every)))
    if idx[-1] != n - 1:
        idx.append(n - 1)
    fig = plt.figure(figsize=(7.2, 3.6), dpi=80)
    view = _FastView(fig, results, goal, title, observed_only)
    frames = []
    for s in idx:
        view.show(np.asarray(positions), s)
        fig.canvas.draw()
        buf = np.asarray(fig.canvas.buffer_rgba())
        frames.append(Image.fromarray(buf[..., :3].copy()))
    plt.close(fig)
    return frames


class _FastView:
    """The artists of :func:`fast_frames`' figure, drawn once; :meth:`show` sets them to a call."""

    def __init__(self, fig, results: Sequence, goal, title: str, observed_only: bool):
        self.results, self.observed_only = results, observed_only
        ax = fig.add_axes([0.03, 0.08, 0.44, 0.84])
        _workspace(ax, title)
        self.plan_line, = ax.plot([], [], "-", lw=1, zorder=2)
        self.plan_dots, = ax.plot([], [], ".", ms=3, zorder=2)
        self.hist_line, = ax.plot([], [], "-", color="0.3", lw=1.6, zorder=3)
        self.agent, = ax.plot([], [], "^", color="k", ms=8, zorder=5)
        self.distal, = ax.plot([], [], "o", mfc="none", mec="purple", ms=10, zorder=4)
        if goal is not None and float(goal[1]) == 1.0:
            ax.plot(goal[0], 0.9, "*", color="orange", ms=11, mec="k", zorder=4)
        self.txt = ax.text(0.02, 0.98, "", ha="left", va="top", transform=ax.transAxes, fontsize=8)
        self.gtxt = ax.text(0.02, 0.02, "", ha="left", va="bottom", transform=ax.transAxes, fontsize=7)
        self.t = np.arange(1, len(results) + 1)
        self._energies(fig.add_axes([0.58, 0.57, 0.39, 0.36]))
        self._categories(fig.add_axes([0.58, 0.1, 0.39, 0.33]))

    def _energies(self, axf) -> None:
        n, t, results = len(self.results), self.t, self.results
        self.ev = np.array([r.evidence_fe for r in results])
        self.ex = np.array([r.expected_fe for r in results])
        axf.plot(t, self.ev, color="#3f007d", lw=0.5, alpha=0.25)
        axf.plot(t, self.ex, color="#74c476", lw=0.5, alpha=0.25)
        self.evl, = axf.plot([], [], color="#3f007d", lw=1.2, label="evidence FE")
        self.exl, = axf.plot([], [], color="#74c476", lw=1.2, label="expected FE")
        axf.set_xlim(1, max(n, 2))
        axf.set_ylim(0, np.nanmax(np.concatenate([self.ev, self.ex])) * 1.05 + 1e-9)
        axf.legend(fontsize=6, frameon=False)
        axf.set_title("free energy", fontsize=8)
        axf.tick_params(labelsize=6)
        self.axf = axf

    def _categories(self, axc) -> None:
        n, t = len(self.results), self.t
        self.probs = np.array([np.asarray(r.category_probs) if r.category_probs is not None else np.full(3, np.nan)
                               for r in self.results])
        self.cl = []
        for i, name in enumerate(CAT_NAMES):
            axc.plot(t, self.probs[:, i], color=CAT_COLOURS[name], lw=0.5, alpha=0.25)
            self.cl.append(axc.plot([], [], color=CAT_COLOURS[name], lw=1.2, label=name)[0])
        axc.set_xlim(1, max(n, 2))
        axc.set_ylim(0, 1.05)
        axc.legend(fontsize=6, frameon=False, ncol=3)
        axc.set_title("expected goal: category confidence", fontsize=8)
        axc.tick_params(labelsize=6)
        self.vf = self.axf.axvline(1, color="k", lw=0.8)
        self.vc = axc.axvline(1, color="k", lw=0.8)

    def show(self, pos: np.ndarray, s: int) -> None:
        r, t = self.results[s], self.t
        wp = window_positions(r)
        c = CAT_COLOURS.get(r.category, "k")
        self.plan_line.set_data(wp[r.past - 1:, 0], wp[r.past - 1:, 1])
        self.plan_dots.set_data(wp[r.past:, 0], wp[r.past:, 1])
        self.plan_line.set_color(c)
        self.plan_dots.set_color(c)
        h = pos[: s + 1]
        self.hist_line.set_data(h[:, 0], h[:, 1])
        self.agent.set_data([h[-1, 0]], [h[-1, 1]])
        ds = None if r.distal_step is None else int(round(r.distal_step)) - 1 - int(r.window_start)
        if ds is not None and 0 <= ds < len(wp):
            self.distal.set_data([wp[ds, 0]], [wp[ds, 1]])
        else:
            self.distal.set_data([], [])
        self.txt.set_text(f"t={r.current}" + ("" if r.distal_step is None else f"  distal {r.distal_step:.1f}"))
        self.gtxt.set_text(f"{'inferred' if self.observed_only else 'expected'} goal: {r.category} "
                           f"({r.category_confidence:.2f}), x={r.goal_x:.3f}")
        self.evl.set_data(t[: s + 1], self.ev[: s + 1])
        self.exl.set_data(t[: s + 1], self.ex[: s + 1])
        for i, line in enumerate(self.cl):
            line.set_data(t[: s + 1], self.probs[: s + 1, i])
        self.vf.set_xdata([s + 1, s + 1])
        self.vc.set_xdata([s + 1, s + 1])


def write_gif(frames: List, path: Path, fps: float = 8.0, mp4: bool = True) -> List[Path]:
    """Writes ``path`` (.gif) from PIL frames; also ``path.with_suffix('.mp4')`` when ffmpeg is
    available and ``mp4``. Returns the files written."""
    path = Path(path)
    if not frames:
        raise ValueError("no frames")
    # a shared adaptive palette keeps the GIF small and flicker-free
    pal = frames[len(frames) // 2].quantize(colors=64)
    q = [f.quantize(palette=pal) for f in frames]
    durations = [int(1000 / fps)] * (len(q) - 1) + [1500]
    q[0].save(path, save_all=True, append_images=q[1:], duration=durations, loop=0, optimize=True)
    written = [path]
    ff = shutil.which("ffmpeg")
    if mp4 and ff:
        out = _write_mp4(ff, frames, path.with_suffix(".mp4"), fps)
        if out is not None:
            written.append(out)
    return written


def _write_mp4(ffmpeg: str, frames: List, out: Path, fps: float) -> Optional[Path]:
    """The frames as an MP4 (ffmpeg's default encoder for .mp4: H.264 where it has libx264;
    yuv420p, so even sizes: odd edges are cropped). An ffmpeg that fails gives a warning with
    its message, not an error (the GIF is already written), and leaves no MP4 behind."""
    with tempfile.TemporaryDirectory() as tmp:
        for i, f in enumerate(frames):
            w, h = f.width - f.width % 2, f.height - f.height % 2
            f.crop((0, 0, w, h)).save(Path(tmp) / f"f{i:04d}.png")
        cmd = [ffmpeg, "-y", "-loglevel", "error", "-framerate", str(fps), "-i",
               str(Path(tmp) / "f%04d.png"), "-pix_fmt", "yuv420p", str(out)]
        try:
            r = subprocess.run(cmd, capture_output=True, text=True)
        except OSError as e:
            r = subprocess.CompletedProcess(cmd, -1, "", str(e))
    if r.returncode == 0 and out.is_file():
        return out
    out.unlink(missing_ok=True)  # a partial file, or an older episode's
    msg = (r.stderr or "").strip().splitlines()[-1:] or [f"exit code {r.returncode}"]
    warnings.warn(f"{ffmpeg} did not write {out} ({msg[0]}); only the GIF was written", RuntimeWarning,
                  stacklevel=3)
    return None


def stitch(frame_lists: Sequence[List]) -> List:
    """Concatenates several episodes' frames into one animation."""
    out: List = []
    for fl in frame_lists:
        out.extend(fl)
    return out
