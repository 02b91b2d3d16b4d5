"""Where the tests find the shared real recordings: ``$ARMIK_SHARED_DATA``, else ``../shared/data`` beside the repository."""

from __future__ import annotations

import os
from pathlib import Path


def shared_data() -> Path:
    """The folder of the shared recordings (it may not exist: the tests that need it skip and say so)."""
    env = os.environ.get("ARMIK_SHARED_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[2] / "shared" / "data"
