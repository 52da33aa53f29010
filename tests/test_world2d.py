"""pytest of the 2D mobile agent world (issue 3): authors' data, obstacle, determinism, errors."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import tglean_rs
from tglean_rs.worlds import Mobile2D, mobile2d

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("TGLEAN_DATA_DIR", ROOT.parent / "shared" / "data" / "tglean-2dagent"))


def authors(name):
    path = DATA / f"2dagent_{name}.npy"
    if not path.exists():
        pytest.skip(f"authors' data {path} not found (set TGLEAN_DATA_DIR)")
    return np.load(path)


@pytest.mark.parametrize("name", ["a", "lr"])
def test_reaching_rows_match_the_authors(name):
    theirs, ours = authors(name), mobile2d.dataset(name)
    assert ours.shape == theirs.shape and ours.dtype == np.float64
    p, q = mobile2d.from_polar(ours[:25, :, :2]), mobile2d.from_polar(theirs[:25, :, :2])
    err = np.hypot(*(p - q).transpose(2, 0, 1)).max(axis=1)
    assert (err <= 0.011).all(), err
    dt = np.abs(ours[:25, :, 4].argmax(1) - theirs[:25, :, 4].argmax(1))
    assert (dt <= 1).all(), dt
    np.testing.assert_array_equal(ours[:25, :, 2:4], theirs[:25, :, 2:4])


def test_cycling_rows_match_the_authors():
    theirs, ours = authors("a"), mobile2d.dataset("a")
    for s in (25, 26):
        assert ours[s, 0, 3] == theirs[s, 0, 3]
        p, q = mobile2d.from_polar(ours[s, :, :2]), mobile2d.from_polar(theirs[s, :, :2])
        assert (p[21, 0] < 0.5) == (q[21, 0] < 0.5)
        rms = np.sqrt((np.sum((p - q) ** 2, axis=1)).mean())
        assert rms <= 0.03, rms


def test_agent_never_enters_the_obstacle():
    rng = np.random.default_rng(5)
    w = Mobile2D()
    blocked = 0
    for i in range(3000):
        if i % 500 == 0:
            w.reset(rng.uniform(0.3, 0.7), 0.45 if rng.random() < 0.5 else 0.55)
        if rng.random() < 0.5:
            w.step(heading=rng.uniform(-7, 7), speed=rng.uniform(0, 0.08))
        else:
            w.step((rng.uniform(0.35, 0.65), rng.uniform(0.475, 0.525)), max_step=0.2)
        blocked += w.collided
        x, y = w.position
        dx = max(abs(x - 0.5) - 0.15, 0.0)
        dy = max(abs(y - 0.5) - 0.025, 0.0)
        assert np.hypot(dx, dy) >= 0.005 - 1e-5, (i, x, y)
    assert blocked > 50


def test_same_seed_same_bytes():
    for name in mobile2d.DATASET_NAMES:
        assert mobile2d.dataset(name, seed=4).tobytes() == mobile2d.dataset(name, seed=4).tobytes()
    assert mobile2d.dataset("gi_cycle", 1).tobytes() != mobile2d.dataset("gi_cycle", 2).tobytes()


def test_observe_matches_polar_and_positions():
    w = Mobile2D()
    np.testing.assert_allclose(w.observe(), [-0.6747, 0.6403], atol=1e-4)
    for _ in range(5):
        obs = w.step((0.5, 0.9))
    assert w.position == pytest.approx((0.5, 0.225))
    np.testing.assert_allclose(obs, mobile2d.to_polar(np.array(w.position)))
    assert w.positions().shape == (6, 2)
    w.step_goto(0.25, 0.5)
    assert w.speed > 0


def test_bad_input_raises_clear_errors():
    w = Mobile2D()
    with pytest.raises(tglean_rs.NonFiniteError):
        w.step(heading=float("nan"), speed=0.01)
    with pytest.raises(tglean_rs.NonFiniteError):
        w.step((float("nan"), 0.5))
    # A target past a wall is allowed (a poor plan can point there): the wall stops the agent.
    w.reset(0.95, 0.2)
    for _ in range(5):
        w.step((1.5, 0.2))
    assert w.collided and w.position[0] < 1.0
    w.reset(0.5, 0.1)
    with pytest.raises(tglean_rs.RangeError):
        w.reset(-0.1, 0.5)
    with pytest.raises(ValueError, match="obstacle"):
        w.reset(0.5, 0.5)
    with pytest.raises(tglean_rs.RangeError, match="speed"):
        w.step(heading=0.0, speed=-1.0)
    for speed in (-1.0, 1e300):  # the teacher's controller takes the same speeds
        with pytest.raises(tglean_rs.RangeError, match="speed"):
            w.step_goto(0.5, 0.9, speed=speed)
    with pytest.raises(ValueError, match="unknown dataset"):
        mobile2d.dataset("nope")
    with pytest.raises(ValueError, match="give a target"):
        w.step()
    with pytest.raises(ValueError, match="not both"):
        w.step((0.5, 0.5), heading=0.0)
    with pytest.raises(ValueError, match=r"target must be \(x, y\), got 3 values"):
        w.step((0.5, 0.5, 0.5))
    # bools are no numbers here (the wrapper took float(True) = 1.0)
    for call in (lambda: w.step((True, 0.5)), lambda: w.step(heading=0.0, speed=True),
                 lambda: w.reset(0.5, 0.1, True), lambda: w.overlaps_at(np.True_, 0.5)):
        with pytest.raises(TypeError, match="not a bool"):
            call()


def test_overlaps_at_says_where_the_agent_cannot_be():
    """Outside the workspace no collider reaches, and overlaps_at said False where reset
    refuses the position."""
    w = Mobile2D()
    for x, y in ((-0.5, 0.5), (0.5, 1.2), (2.0, -3.0)):
        assert w.overlaps_at(x, y), (x, y)
        with pytest.raises(tglean_rs.RangeError):
            w.reset(x, y)
    assert w.overlaps_at(0.5, 0.5) and w.overlaps_at(0.0, 0.3)  # the obstacle, a wall
    assert not w.overlaps_at(0.5, 0.2)


def test_cli_generate_writes_npy(tmp_path):
    from tglean_rs import cli

    out = tmp_path / "lr8.npy"
    assert cli.main(["generate", "lr8", "--out", str(out)]) == 0
    np.testing.assert_array_equal(np.load(out), mobile2d.dataset("lr8"))
    import json

    record = json.loads((tmp_path / "lr8.npy.json").read_text())  # what was generated, and by which build
    assert (record["set"], record["seed"], record["package_version"]) == ("lr8", 0, tglean_rs.__version__)
    assert cli.main(["generate", "lr8", "--out", str(out)]) == 0  # its own earlier record is replaced
    (tmp_path / "other.npy.json").write_text('{"command": "train"}')  # another's is not
    assert cli.main(["generate", "lr8", "--out", str(tmp_path / "other.npy")]) == 2
    assert json.loads((tmp_path / "other.npy.json").read_text()) == {"command": "train"}
    assert not (tmp_path / "other.npy").exists()  # refused before the data is written
    bare = tmp_path / "lr8_bare"  # written under the name given (np.save alone appends .npy)
    assert cli.main(["generate", "lr8", "--out", str(bare)]) == 0
    assert bare.exists() and not (tmp_path / "lr8_bare.npy").exists()
    np.testing.assert_array_equal(np.load(bare), mobile2d.dataset("lr8"))
    assert cli.main(["generate", "lr8", "--out", str(tmp_path)]) == 2  # a directory
    # the set is replaced whole (it was written in place: a Ctrl-C left half of it), and a
    # read-only file is refused before the set is generated; no temporary is left either way
    out.chmod(0o444)
    assert cli.main(["generate", "lr4", "--out", str(out)]) == 2
    np.testing.assert_array_equal(np.load(out), mobile2d.dataset("lr8"))
    out.chmod(0o640)
    assert cli.main(["generate", "lr4", "--out", str(out)]) == 0
    np.testing.assert_array_equal(np.load(out), mobile2d.dataset("lr4"))
    assert out.stat().st_mode & 0o777 == 0o640 and not list(tmp_path.glob(".*tmp*"))
    r = subprocess.run(
        [sys.executable, "-m", "tglean_rs.cli", "generate", "nope"], capture_output=True, text=True
    )
    assert r.returncode != 0 and "invalid choice" in r.stderr


def test_plot_writes_png(tmp_path):
    pytest.importorskip("matplotlib")
    path = tmp_path / "a.png"
    mobile2d.plot_trajectories(mobile2d.dataset("lr8"), str(path))
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
