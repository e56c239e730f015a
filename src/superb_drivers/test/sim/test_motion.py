"""PlantMotion's chunk: the plant's (n, 7) array taken as it is, anything else stacked."""

from __future__ import annotations

import numpy as np
from superb_drivers.sim.motion import _columns_of


def test_the_plants_chunk_is_taken_whole_and_other_columns_are_not():
    # rows (t, q0, q1, qd0, qd1, qdd0, qdd1) in one array of their own, as the plant's
    arr = np.arange(70, dtype=float).reshape(10, 7).copy()
    assert _columns_of(arr[:, 0], arr[:, 1:3], arr[:, 3:5], arr[:, 5:7]) is arr
    # the same base in another order, another width, or separate arrays: not the chunk
    assert _columns_of(arr[:, 0], arr[:, 3:5], arr[:, 1:3], arr[:, 5:7]) is None
    wide = np.zeros((10, 8))
    assert _columns_of(wide[:, 0], wide[:, 1:3], wide[:, 3:5], wide[:, 5:7]) is None
    assert _columns_of(arr[:, 0].copy(), arr[:, 1:3], arr[:, 3:5], arr[:, 5:7]) is None
