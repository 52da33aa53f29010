"""Shared fixtures: where the authors' data and checkpoint live (../shared from the project); a
child Python interrupted by SIGINT (:func:`run_interrupted`)."""

import signal
import subprocess
import sys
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
