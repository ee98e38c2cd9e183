"""navlib.distance: the compiled point-to-shape distance against its own code run uncompiled, against
the polygon distance (an independent construction), and its ``limit`` pruning."""

import math

import numpy as np
import pytest

from navlib.distance import _nearest_gaps, distance_to_boxes, distance_to_circles, distance_to_polygon, nearest_gaps
from navlib.geometry import box_corners


def scene(seed: int, n_boxes: int = 30, n_circles: int = 10, n_points: int = 200):
    rng = np.random.default_rng(seed)
    boxes = np.column_stack((rng.uniform(-5, 5, (n_boxes, 2)), rng.uniform(0.05, 2.0, (n_boxes, 2)),
                             rng.uniform(-math.pi, math.pi, n_boxes)))
    circles = np.column_stack((rng.uniform(-5, 5, (n_circles, 2)), rng.uniform(0.05, 1.0, n_circles)))
    return rng.uniform(-7, 7, (n_points, 2)), boxes, circles


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("limit", [math.inf, 0.5, 0.0])
def test_the_compiled_kernel_answers_as_its_code_run_uncompiled(seed, limit):
    pts, boxes, circles = scene(seed)
    np.testing.assert_allclose(_nearest_gaps(pts, boxes, circles, limit),
                               _nearest_gaps.py_func(pts, boxes, circles, limit), rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_a_box_is_as_far_as_its_outline_and_zero_inside(seed):
    pts, boxes, _ = scene(seed, n_boxes=1)
    outline = box_corners(*boxes[0])
    want = distance_to_polygon(pts, outline)                      # segments and even-odd, not the kernel's
    np.testing.assert_allclose(distance_to_boxes(pts, boxes), want, atol=1e-9)
    assert distance_to_boxes(boxes[:, :2], boxes)[0] == 0.0      # the centre is inside


def test_a_circle_is_its_centre_distance_less_its_radius_and_zero_inside():
    circles = np.array([[1.0, 2.0, 0.5]])
    pts = np.array([[1.0, 2.0], [1.3, 2.0], [4.0, 6.0]])
    np.testing.assert_allclose(distance_to_circles(pts, circles), [0.0, 0.0, 5.0 - 0.5])


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("limit", [0.05, 0.4, 1.5])
def test_pruning_keeps_every_answer_within_the_limit_and_only_says_beyond_it(seed, limit):
    pts, boxes, circles = scene(seed, n_boxes=200)
    exact = nearest_gaps(pts, boxes, circles)
    pruned = nearest_gaps(pts, boxes, circles, limit)
    near = exact <= limit
    assert near.any() and (~near).any()
    np.testing.assert_array_equal(pruned[near], exact[near])
    assert (pruned[~near] > limit).all()


def test_no_shapes_is_infinitely_far():
    assert np.isinf(nearest_gaps(np.zeros((3, 2)), np.zeros((0, 5)), np.zeros((0, 3)))).all()
