"""navlib.beams: what a scan proves free (the local map's and the planner's clearing rule)."""

from __future__ import annotations

import numpy as np
import pytest

from navlib import beams

ANGLES = np.deg2rad(np.arange(-90.0, 90.01, 1.0))
MARGIN = 0.1


@pytest.mark.parametrize("fn", [beams.seen_through, beams.seen_through.py_func], ids=["compiled", "python"])
def test_a_point_is_seen_through_only_when_its_beam_returns_beyond_it_by_the_margin(fn):
    ranges = np.full(len(ANGLES), 3.0)
    ranges[10] = np.inf                    # no return: clears up to range_max
    ranges[20] = np.nan                    # proves nothing
    ranges[30] = 0.01                      # below range_min: proves nothing
    bearing = ANGLES[[0, 0, 0, 10, 10, 20, 30]]
    dist = np.array([3.0 - 2 * MARGIN, 3.0 - MARGIN / 2, 3.5, 5.0, 6.0, 1.0, 1.0])
    got = fn(dist * np.cos(bearing), dist * np.sin(bearing), ranges, ANGLES, 0.02, 5.6, MARGIN, True)
    assert got.tolist() == [True, False, False, True, False, False, False]
    # With clear_on_max_range off, a beam without return proves nothing.
    got = fn(dist * np.cos(bearing), dist * np.sin(bearing), ranges, ANGLES, 0.02, 5.6, MARGIN, False)
    assert got.tolist() == [True, False, False, False, False, False, False]


def test_behind_the_laser_nothing_is_seen_through():
    ranges = np.full(len(ANGLES), 5.0)
    assert not beams.seen_through(np.array([-1.0]), np.array([0.0]), ranges, ANGLES, 0.02, 5.6, MARGIN, True)[0]
