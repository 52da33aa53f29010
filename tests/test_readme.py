"""The README's Usage block runs as written, at small sizes: fewer epochs and iterations, and
the authors' checkpoint from ../shared in place of "path/to/parameters" (where it is absent,
as in a user's fresh clone, the shipped network stands in for it)."""

import re
from pathlib import Path

import pytest

import tglean_rs

README = Path(__file__).resolve().parent.parent / "README.md"


def usage_block() -> str:
    text = README.read_text()
    usage = text[text.index("## Usage"):]
    return re.search(r"```python\n(.*?)```", usage, re.S).group(1)


def capped(cls, most: int):
    """``cls`` with at most ``most`` iterations per call (constructor and per-call overrides)."""

    def make(*args, **kw):
        kw["iterations"] = min(kw.get("iterations", most), most)
        return cls(*args, **kw)

    return make


def test_the_readme_usage_block_runs(tmp_path, monkeypatch):
    from conftest import REFERENCE

    code = usage_block()
    import_line = 'Network.from_libpvrnn("path/to/parameters", NetworkConfig.experiment1())'
    assert import_line in code and "epochs=10_000" in code
    if REFERENCE.is_dir():
        code = code.replace("path/to/parameters", str(REFERENCE / "parameters"))
    else:
        code = code.replace(import_line, 'tglean_rs.shipped_network("exp1b")')
    code = re.sub(r"epochs=[0-9_]+", "epochs=3", code)
    code = code.replace("iterations=200)", "iterations=2)")  # the per-call override
    monkeypatch.chdir(tmp_path)  # the checkpoint it writes
    monkeypatch.setattr(tglean_rs, "Planner", capped(tglean_rs.Planner, 3))
    monkeypatch.setattr(tglean_rs, "GoalInferencer", capped(tglean_rs.GoalInferencer, 3))
    real = tglean_rs.regress_sequence
    monkeypatch.setattr(tglean_rs, "regress_sequence", lambda *a, **k: real(*a, **dict(k, iterations=3)))
    scope: dict = {}
    exec(compile(code, str(README) + ":Usage", "exec"), scope)
    assert (tmp_path / "exp1b.tgl").exists()
    assert scope["loop"].object_position.shape[1] == 3 and scope["whole"].plan.shape == (40, 5)
    assert scope["ref"].config.train["lr"] == pytest.approx(1e-4)
