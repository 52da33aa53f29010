"""Python face of the Experiment 2 world: API, errors, determinism, rendering."""

import re
import sys

import numpy as np
import pytest

from tglean_rs import NonFiniteError, RangeError, ShapeError
from tglean_rs.worlds import humanoid


def test_reset_step_observe():
    h = humanoid.Humanoid((0.3, 0.05), 0.5)
    o = h.observe()
    assert o["joints"].shape == (14,) and o["head"].shape == (2,)
    assert np.allclose(o["object_position"][:2], [0.3, 0.05], atol=1e-3)
    home = humanoid.constants()["home"][:14]
    for _ in range(3):
        o = h.step(home)
    assert h.steps == 3
    assert not o["grasped"]
    assert h.link_poses().shape == (16, 7)
    o = h.reset((0.2, -0.1), "swing")
    assert h.steps == 0 and abs(o["object_position"][1] + 0.1) < 1e-3
    h.step(home)
    o = h.reset()  # the current scene again
    assert h.steps == 0 and abs(o["object_position"][1] + 0.1) < 1e-3 and h.goal == "swing"
    with pytest.raises(RangeError):
        h.reset((1.0, 0.0))
    assert h.object_xy == (0.2, -0.1)  # a refused scene leaves the current one
    h.reset((0.3, 0.0), 0.4)
    h.reset((0.3, 0.0), None)  # None is a swing, as everywhere else
    assert h.goal is None
    h.reset()
    assert h.goal is None


def test_bad_input_raises_python_exceptions():
    h = humanoid.Humanoid()
    with pytest.raises(ShapeError):
        h.step([0.0] * 13)
    with pytest.raises(ShapeError, match="1-D array of 14"):
        h.step(np.zeros((2, 7)))  # 14 values, but not a row of targets
    from tglean_rs.worlds import Humanoid

    assert Humanoid is humanoid.Humanoid
    t = [0.0] * 14
    t[2] = float("nan")
    with pytest.raises(NonFiniteError):
        h.step(t)
    with pytest.raises(RangeError):
        h.reset((1.0, 0.0), 0.0)
    with pytest.raises(RangeError):
        h.reset((0.3, 0.0), 2.0)
    with pytest.raises(ShapeError, match="object_xy"):
        h.reset((0.3,), 0.0)
    with pytest.raises(ValueError, match="goal must be a float in .* or 'swing', got 'dance'"):
        h.reset((0.3, 0.0), "dance")
    with pytest.raises(ValueError, match="goal must be a float in .* got True"):  # was goal 1.0
        humanoid.Humanoid((0.3, 0.0), True)
    with pytest.raises(TypeError, match="not bools"):
        h.step([True] + [0.0] * 13)
    for call in (lambda: humanoid.Humanoid((0.3, 0.0), 0.0, tracking_noise=True),
                 lambda: humanoid.Humanoid((0.3, 0.0), 0.0, noise_seed=np.True_),
                 lambda: humanoid.Humanoid((0.3, False)), lambda: h.reset((0.3, False)),
                 lambda: humanoid.teach((0.3, False), 0.0)):
        with pytest.raises(TypeError, match="not a bool"):
            call()
    for targets in (["0.1"] * 14, np.ma.array([0.0] * 14, mask=[True] * 14)):  # parsed; masked values read
        with pytest.raises(TypeError, match="targets: "):
            h.step(targets)
    for seed in (1.7, "3"):  # int() took them as 1 and 3; the bindings' check now sees them
        with pytest.raises(TypeError, match=re.escape(f"want an int, got {seed!r}")) as e:
            humanoid.Humanoid((0.3, 0.0), 0.0, noise_seed=seed)
        if sys.version_info >= (3, 11):  # PyO3's exception note names the argument
            assert e.value.__notes__ == ["while processing 'noise_seed'"]
    with pytest.raises(ValueError, match="n_place \\+ n_swing must be >= 1"):
        humanoid.dataset(n_place=0, n_swing=0)
    # refused before anything is allocated (it used to abort the process)
    with pytest.raises(ValueError, match="at most 65536 trajectories"):
        humanoid.dataset(n_place=10**12, n_swing=0)


def test_ctrl_c_ends_dataset_generation_even_as_the_first_call():
    """SIGINT during the first call of a fresh process: KeyboardInterrupt within a fraction
    of a second (it used to run to the end, then fail loading numpy's C API with a
    PanicException)."""
    from conftest import assert_call_interrupted

    setup = "from tglean_rs.worlds import humanoid\n"
    assert_call_interrupted(setup, "humanoid.dataset(n_place=40, n_swing=40, threads=2)")


def test_dataset_layout_determinism_and_replay():
    d = humanoid.dataset(seed=5, n_place=2, n_swing=1)
    assert d["raw"].shape == (3, 100, 20) and d["scaled"].shape == (3, 100, 20)
    assert np.all(np.abs(d["scaled"]) <= 1.0)
    assert np.allclose(humanoid.unscale(d["scaled"], d["lo"], d["hi"]), d["raw"])
    lo, hi = d["lo"].tolist(), d["hi"].tolist()  # plain lists work as well
    assert np.allclose(humanoid.unscale(d["scaled"][0].tolist(), lo, hi), d["raw"][0])
    with pytest.raises(ValueError, match="unscale: every hi must be above its lo"):
        humanoid.unscale(d["scaled"][0], hi, lo)
    assert d["goal"][2] is None and d["raw"][2, :, 19].max() == 0.0
    assert all(d["success"]), d["report"]
    d2 = humanoid.dataset(seed=5, n_place=2, n_swing=1, threads=1)
    assert d["raw"].tobytes() == d2["raw"].tobytes()
    # replaying the recorded targets reproduces the recorded joint angles exactly
    frames = list(humanoid.replay(d, 0))
    assert np.array_equal(frames[-1].observe()["joints"], d["raw"][0, -1, :14])
    # the teacher for one task gives that task's dataset row, for a place and a swing
    for i in (1, 2):
        t = humanoid.teach(d["object_start"][i], "swing" if d["goal"][i] is None else d["goal"][i])
        assert t["raw"].tobytes() == d["raw"][i].tobytes()
        assert t["targets"].shape == (99, 14) and t["object_path"].shape == (100, 3)
        assert t["success"] and (np.isnan(t["place_error"]) == (d["goal"][i] is None))
    with pytest.raises(RangeError):
        humanoid.teach((1.0, 0.0), 0.0)


def test_render_png_and_gif(tmp_path):
    pytest.importorskip("matplotlib")
    pytest.importorskip("PIL")
    d = humanoid.dataset(seed=1, n_place=1, n_swing=0)
    gif = tmp_path / "place.gif"
    paths = humanoid.render_frames(humanoid.replay(d, 0), str(tmp_path), every=33, gif=str(gif))
    assert len(paths) == 4 and gif.stat().st_size > 1000
    with pytest.raises(ValueError, match="every = 0"):
        humanoid.render_frames(humanoid.replay(d, 0), str(tmp_path), every=0)
    with pytest.raises(ValueError, match="no frames"):
        humanoid.render_frames([], str(tmp_path), gif=str(tmp_path / "none.gif"))
