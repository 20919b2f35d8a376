"""Shared test settings: CPU only, strict dtype promotion inside jwnn kernels is tested per module."""
import os
from pathlib import Path

import pytest

os.environ.setdefault("JAX_PLATFORMS", "cpu")

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
CLIPS = SHARED / "clips"


@pytest.fixture(scope="session")
def shared_clips() -> Path:
    if not CLIPS.is_dir():
        pytest.skip("../shared/clips is not beside the checkout")
    return CLIPS
