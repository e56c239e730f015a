"""Fixtures of every superb_drivers test."""

from __future__ import annotations

import gc
from collections.abc import Iterator

import pytest


@pytest.fixture(autouse=True)
def frozen_heap() -> Iterator[None]:
    """The objects of the earlier tests of this pytest process leave the collector's
    generations for the test (``gc.freeze``), as the product's cyclic processes freeze theirs
    at start-up (``drive.realtime.freeze_gc``): a full collection over a heap that every test
    so far has grown stalled the SYNC thread of an in-process master for 0.4 s in a CI run,
    longer than the tests' feedback timeout. Given back (``gc.unfreeze``) after the test."""
    gc.freeze()
    yield
    gc.unfreeze()
