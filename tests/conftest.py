"""Shared test fixtures: the sample data in ../shared/data (never copied into the repo)."""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = (ROOT / ".." / "shared" / "data").resolve()
FIXTURES = DATA / "fixtures" / "bvh"
ZEGGS_9J = DATA / "zeggs-9j"
ZEGGS_067 = DATA / "zeggs-067"
SPEECH = DATA / "speech"


def all_bvh_files() -> list[Path]:
    """Every BVH in ../shared/data."""
    return sorted(DATA.rglob("*.bvh"))


@pytest.fixture(scope="session")
def data_dir() -> Path:
    if not DATA.is_dir():
        pytest.skip(f"sample data not found at {DATA}")
    return DATA
