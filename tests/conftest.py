"""Shared fixtures: the real data directory (``../shared/vividex-data`` or ``$VIVIDEX_DATA``)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

#: The five Protocol #1 sequences (shared/vividex-data/README.md).
PROTOCOL1 = {
    "006_mustard_bottle": "ycb-006_mustard_bottle-20200709-subject-01-20200709_143211",
    "005_tomato_soup_can": "ycb-005_tomato_soup_can-20200709-subject-01-20200709_142853",
    "004_sugar_box": "ycb-004_sugar_box-20200918-subject-06-20200918_113441",
    "052_extra_large_clamp": "ycb-052_extra_large_clamp-20200709-subject-01-20200709_152843",
    "025_mug": "ycb-025_mug-20200709-subject-01-20200709_150949",
}


def _data_dir() -> Path | None:
    env = os.environ.get("VIVIDEX_DATA")
    for candidate in ([Path(env)] if env else []) + [REPO.parent / "shared" / "vividex-data"]:
        if candidate.is_dir():
            return candidate.resolve()
    return None


@pytest.fixture(scope="session")
def data_dir() -> Path:
    d = _data_dir()
    if d is None:
        pytest.skip("real data not found (../shared/vividex-data or $VIVIDEX_DATA)")
    return d


@pytest.fixture(autouse=True)
def _no_implicit_data(monkeypatch):
    """Tests pass data explicitly; the environment variable must not leak into 'no data' tests."""
    monkeypatch.delenv("VIVIDEX_DATA", raising=False)


def traj_path(data_dir: Path, seq: str) -> str:
    return str(data_dir / "trajectories" / "ycb" / f"{seq}.npz")
