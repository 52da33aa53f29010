"""Shared fixtures: where the authors' data and checkpoint live (../shared from the project)."""

from pathlib import Path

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
