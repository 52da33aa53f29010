"""The optional plot extra (matplotlib, Pillow): without it, a clear error naming the install;
with ffmpeg, animations also as MP4."""

import os
import shutil
import sys

import pytest

from tglean_rs import cli
from tglean_rs._extras import PLOT_EXTRA, pyplot, require
from tglean_rs.experiments import demo


def test_a_missing_plot_extra_is_named_with_its_install_command(monkeypatch, tmp_path, capsys):
    """Without matplotlib (`pip install .` has no plot extra) figures raise ModuleNotFoundError
    naming the extra, and the CLI prints it as an error (exit 2) before it starts working, not
    a traceback after it."""
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ModuleNotFoundError
    monkeypatch.setitem(sys.modules, "PIL.Image", None)
    for call in (pyplot, lambda: require("PIL.Image")):
        with pytest.raises(ModuleNotFoundError, match="plot") as err:
            call()
        assert PLOT_EXTRA in str(err.value)
    ran = []
    monkeypatch.setattr(demo, "run", lambda *a, **k: ran.append(1))
    assert cli.main(["demo", "--out", str(tmp_path)]) == 2
    assert PLOT_EXTRA in capsys.readouterr().err
    assert not ran, "the check comes before any work"
    # A figure drawn by a command that is not checked up front reports the same way.
    monkeypatch.setattr(cli, "DRAWS", ())
    monkeypatch.setattr(demo, "run", lambda *a, **k: pyplot())
    assert cli.main(["demo", "--out", str(tmp_path)]) == 2
    assert PLOT_EXTRA in capsys.readouterr().err


def test_the_plot_extra_loads_when_installed():
    plt = pyplot()
    assert plt.get_backend().lower() == "agg"
    assert require("PIL.Image").__name__ == "PIL.Image"


def test_training_progress_without_tqdm_is_a_line_on_stderr(monkeypatch, capfd):
    """``progress=True`` without tqdm (no extra installs it) still reports: lines on stderr."""
    import numpy as np

    from tglean_rs import Network, NetworkConfig

    monkeypatch.setitem(sys.modules, "tqdm", None)  # import tqdm -> ModuleNotFoundError
    cfg = NetworkConfig.from_toml_str("[layers]\nd=[4]\nz=[1]\ntau=[2.0]\nw=[0.01]\n[output]\ndims=2\n")
    data = 0.5 * np.sin(np.arange(2 * 6 * 2, dtype=np.float64).reshape(2, 6, 2))
    Network(cfg, seed=0).train(data, epochs=3, progress=True)
    err = capfd.readouterr().err
    assert "epoch 3/3 (100%) rec_err=" in err, err


# ---- animations: the MP4 beside the GIF ------------------------------------------------


def _frames(n=10, size=(101, 75)):
    Image = pytest.importorskip("PIL.Image")
    return [Image.new("RGB", size, (20 * i % 256, 60, 200 - 10 * i)) for i in range(n)]


@pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="no ffmpeg on PATH: only the GIF is written")
def test_an_mp4_is_written_beside_the_gif_when_ffmpeg_is_on_path(tmp_path):
    from tglean_rs.experiments.animate import write_gif

    written = write_gif(_frames(), tmp_path / "a.gif", fps=8.0)
    assert written == [tmp_path / "a.gif", tmp_path / "a.mp4"]
    assert (tmp_path / "a.mp4").stat().st_size > 0
    if shutil.which("ffprobe"):
        import json
        import subprocess

        out = subprocess.run(["ffprobe", "-v", "error", "-count_frames", "-show_entries",
                              "stream=codec_name,width,height,nb_read_frames", "-of", "json",
                              str(tmp_path / "a.mp4")], capture_output=True, text=True, check=True)
        (st,) = json.loads(out.stdout)["streams"]
        assert (st["width"], st["height"]) == (100, 74)  # cropped to even sizes for yuv420p
        assert int(st["nb_read_frames"]) == 10
    assert write_gif(_frames(), tmp_path / "b.gif", mp4=False) == [tmp_path / "b.gif"]


@pytest.mark.skipif(sys.platform == "win32", reason="the fake ffmpeg is a /bin/sh script")
def test_a_failing_ffmpeg_warns_and_keeps_the_gif(tmp_path, monkeypatch):
    from tglean_rs.experiments.animate import write_gif

    bindir = tmp_path / "bin"
    bindir.mkdir()
    fake = bindir / "ffmpeg"
    fake.write_text("#!/bin/sh\necho 'Unknown encoder libx264' >&2\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{bindir}{os.pathsep}{os.environ.get('PATH', '')}")
    (tmp_path / "a.mp4").write_bytes(b"an older episode's")
    with pytest.warns(RuntimeWarning, match="Unknown encoder libx264"):
        written = write_gif(_frames(4), tmp_path / "a.gif")
    assert written == [tmp_path / "a.gif"] and (tmp_path / "a.gif").stat().st_size > 0
    assert not (tmp_path / "a.mp4").exists()
