"""Shared fixtures of the contour tests: where the PNIPAM/PDMS dataset lives."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
DATA = REPO.parent / "shared" / "data" / "pnipam-pdms-bilayer"
TRAIN = [DATA / "train" / "C_PNIPAM_PDMS_1vs1", DATA / "train" / "D_PNIPAM_PDMS_3vs1"]
TEST = [DATA / "test" / "E_PNIPAM_PDMS_5vs1"]


@pytest.fixture
def dataset():
    if not DATA.is_dir():
        pytest.skip(f"the PNIPAM/PDMS dataset is not at {DATA}")
    return DATA
