"""The optional plot extra (matplotlib, Pillow): without it, a clear error naming the install."""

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
