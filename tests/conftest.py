"""Test configuration: non-interactive matplotlib, hypothesis profiles, shared paths."""

from __future__ import annotations

import errno
import os
import sys
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

import matplotlib
import pytest
from hypothesis import HealthCheck, settings

matplotlib.use("Agg")

# "ci": deterministic and without deadlines (CI machines are shared and slow); "dev": more examples.
settings.register_profile(
    "ci", derandomize=True, deadline=None, max_examples=60, suppress_health_check=[HealthCheck.too_slow]
)
settings.register_profile("dev", deadline=None, max_examples=200)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci" if os.environ.get("CI") else "dev"))

REPO = Path(__file__).resolve().parents[1]
SHARED_REFERENCE = REPO.parent / "shared" / "reference"
#: Development support code shared with the benchmarks (the MuJoCo model of the peer), not installed.
sys.path.insert(0, str(REPO / "benchmarks"))


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The repository's top folder."""
    return REPO


class FullDisk:
    """``os`` as :mod:`pedcert.atomic` sees it on a full disk: the named calls raise ENOSPC, the rest is os.

    Install it with ``monkeypatch.setattr(pedcert.atomic, "os", FullDisk("replace", "fsync"))``: a sync or a
    rename into place then fails as it does when the disk fills up.
    """

    def __init__(self, *failing: str) -> None:
        self.failing = failing or ("replace",)

    def __getattr__(self, name: str):
        if name not in self.failing:
            return getattr(os, name)

        def full(*args, **kwargs):
            filename = str(args[1]) if name == "replace" and len(args) > 1 else None
            raise OSError(errno.ENOSPC, "No space left on device", filename)

        return full
