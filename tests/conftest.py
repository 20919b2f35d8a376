"""Shared test settings: CPU only; JAX's persistent compilation cache in one folder for the whole
session (both xdist workers and every ``jwnn`` subprocess the tests start read what another
compiled); strict dtype promotion inside jwnn kernels is tested per module."""
import os
from pathlib import Path

import pytest

os.environ.setdefault("JAX_PLATFORMS", "cpu")
# .pytest_cache/ is ignored by git; JWNN_TEST_CACHE_DIR moves it, JWNN_NO_COMPILE_CACHE=1 turns it off
TEST_CACHE = Path(os.environ.get("JWNN_TEST_CACHE_DIR", Path(__file__).resolve().parents[1] / ".pytest_cache" / "jwnn-xla"))
os.environ.setdefault("JWNN_CACHE_DIR", str(TEST_CACHE))  # the CLI subprocesses' cache too
if os.environ.get("JWNN_NO_COMPILE_CACHE", "") in ("", "0"):
    from jwnn import cache

    cache.enable(TEST_CACHE)

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
CLIPS = SHARED / "clips"


@pytest.fixture(scope="session")
def shared_clips() -> Path:
    if not CLIPS.is_dir():
        pytest.skip("../shared/clips is not beside the checkout")
    return CLIPS
