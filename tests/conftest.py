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


@pytest.fixture(autouse=True)
def _written_bvh_channels_follow_rotations(monkeypatch):
    """Every BVH the suite writes in its own process (`write_bvh` goes through `format_bvh`)
    has no channel step over 90 degrees where the rotation turns little (bvh_checks.py)."""
    from bvh_checks import assert_channels_follow_rotations

    from moglow.motion import bvh

    real = bvh.format_bvh

    def checked(*args, **kwargs):
        text = real(*args, **kwargs)
        if kwargs.get("safe_degrees", bvh.SAFE_MIDDLE_DEGREES) == bvh.SAFE_MIDDLE_DEGREES:
            assert_channels_follow_rotations(text)
        return text

    monkeypatch.setattr(bvh, "format_bvh", checked)
