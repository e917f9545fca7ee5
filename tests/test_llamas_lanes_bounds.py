"""converters/llamas_lanes: a marker row far outside the image is refused before any row is built (issue 11
item 3: ``pixel_start.y = 100000000`` allocated about 800 MB and hung)."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from lanebench.converters import llamas_lanes
from lanebench.converters.llamas_lanes import DerivationError, LaneMarkers


@pytest.mark.parametrize(("start", "end", "row", "original"), [
    ((400, 100_000_000), (420, 700), 100_000_000, "IndexError"),  # a start row beyond the image
    ((400, 700), (420, -100_000_000), -1, None),  # a marker reaching far above the image: the first bad row is -1
])
def test_far_marker_rows_fail_fast_with_bounded_memory(start, end, row, original):
    tracemalloc.start()
    try:
        with pytest.raises(DerivationError) as err:
            llamas_lanes.sample_points(np.array([start, (10, 600)]), np.array([end, (12, 590)]))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert f"pixel row {row}," in err.value.reason
    assert err.value.original == original
    assert peak < 5e6, f"peak {peak / 1e6:.0f} MB"


def test_same_error_through_the_lane_derivation():
    """The first lane to fail is named, as before the check moved (the second lane is the bad one here)."""
    good = LaneMarkers([[400, 600]], [[420, 580]], [[0, 0, 5.0]], [[0, 0, 7.0]])
    far = LaneMarkers([[500, 100_000_000]], [[520, 580]], [[0, 0, 5.0]], [[0, 0, 7.0]])
    with pytest.raises(DerivationError) as err:
        llamas_lanes.lanes_row_values([good, far])
    assert err.value.lane == 1 and "pixel row 100000000," in err.value.reason
