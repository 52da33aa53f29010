"""Shared fixtures: where the authors' data and checkpoint live (../shared from the project); a
child Python interrupted by SIGINT (:func:`run_interrupted`, :func:`assert_call_interrupted`)."""

import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Optional

import pytest

ROOT = Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared"
REFERENCE = SHARED / "reference" / "libpvrnn-2dagent_1bc"
DATA = SHARED / "data" / "tglean-2dagent"


@pytest.fixture(scope="session")
def reference_dir() -> Path:
    if not REFERENCE.is_dir():
        pytest.skip("../shared/reference/libpvrnn-2dagent_1bc is absent (a user's fresh clone)")
    return REFERENCE


@pytest.fixture(scope="session")
def data_dir() -> Path:
    if not DATA.is_dir():
        pytest.skip("../shared/data/tglean-2dagent is absent (a user's fresh clone)")
    return DATA


def run_interrupted(script: str, after: float, again: Optional[float] = None,
                    third: Optional[float] = None):
    """Runs ``script`` in a child Python and sends it SIGINT ``after`` seconds after it prints
    "ready"; with ``again`` (and ``third``), once more that many seconds after each further
    "ready". Returns (exit code, stdout, stderr)."""
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    seen = b""
    try:
        assert proc.stdout.readline().strip() == b"ready"
        time.sleep(after)
        proc.send_signal(signal.SIGINT)
        for wait in (w for w in (again, third) if w is not None):
            while (line := proc.stdout.readline()) and line.strip() != b"ready":
                seen += line
            seen += line
            time.sleep(wait)
            proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()  # never leave a 1e9-epoch run behind
    return proc.returncode, seen + out, err


def assert_call_interrupted(setup: str, call: str, after: float = 1.0, within: float = 3.0) -> None:
    """Runs ``setup`` then the long ``call`` (Python source) in a child Python, sends SIGINT
    ``after`` seconds into the call, and asserts that the call ended with KeyboardInterrupt
    within ``within`` seconds of its start and the child exited cleanly."""
    script = textwrap.dedent(setup) + textwrap.dedent(
        f"""
        print("ready", flush=True)
        t0 = time.perf_counter()
        try:
            {call}
        except KeyboardInterrupt:
            print("stopped after", round(time.perf_counter() - t0, 2), flush=True)
        """
    )
    prelude = "import signal, time\nsignal.signal(signal.SIGINT, signal.default_int_handler)\n"
    code, out, err = run_interrupted(prelude + script, after=after)
    lines = out.decode().splitlines()
    assert code == 0 and lines and lines[0].startswith("stopped after"), (out, err)
    assert float(lines[0].split()[-1]) < within, lines
