"""Shared test fixtures.

Tests that need the real benchmark files and the official tools' outputs read ``../shared/fixtures`` (relative to
the repository root).  Where that folder is absent (a user's clone), they skip with a visible reason; CI has it.
"""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_FIXTURES = REPO.parent / "shared" / "fixtures"


@pytest.fixture(scope="session")
def shared_fixtures() -> Path:
    """Path of ``../shared/fixtures``; skips the test when it is absent."""
    if not SHARED_FIXTURES.is_dir():
        pytest.skip(f"needs the shared benchmark fixtures at {SHARED_FIXTURES} (absent in this clone)")
    return SHARED_FIXTURES
