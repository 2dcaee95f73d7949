"""Shared fixtures: the reference data and corpora in ../shared (present on CI, absent in a user's clone)."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"


@pytest.fixture(scope="session")
def shared() -> Path:
    if not (SHARED / "reference").is_dir():
        pytest.skip("../shared (reference data and corpora) is not beside the checkout")
    return SHARED


@pytest.fixture(scope="session")
def humanml3d_ref(shared: Path) -> Path:
    return shared / "reference" / "humanml3d"


@pytest.fixture(scope="session")
def zoo(shared: Path) -> Path:
    return shared / "data" / "bvh-zoo"


@pytest.fixture(scope="session")
def bandai1(shared: Path) -> Path:
    return shared / "data" / "bandai-namco" / "dataset-1"
