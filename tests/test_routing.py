"""Routes around keep-out boxes for the trajectory NLP's initial guess: straight when clear,
round the boxes at the clearance otherwise, inside the domain, and straight when there is no
way round."""

import numpy as np
import pytest
import shapely

from dcs_gcs.flow import Bounds
from dcs_gcs.trajectory.regions import sealed_to_edges
from dcs_gcs.trajectory.routing import MAX_BOXES, Router

BOUNDS = Bounds(0.0, 2.0, 0.0, 1.0)


def boxes_shape(boxes):
    return shapely.union_all([shapely.box(b[0], b[2], b[1], b[3]) for b in boxes])


def test_a_clear_leg_stays_straight():
    router = Router(np.array([[0.9, 1.1, 0.4, 0.6]]), BOUNDS, 0.05)
    route = router.route(np.array([0.1, 0.1]), np.array([1.9, 0.2]))
    np.testing.assert_array_equal(route, [[0.1, 0.1], [1.9, 0.2]])


@pytest.mark.parametrize(
    ("boxes", "a", "b"),
    [
        ([[0.8, 1.2, 0.3, 0.7]], [0.5, 0.5], [1.5, 0.5]),  # round one box
        ([[1.4, 1.6, 0.0, 0.35]], [1.2, 0.1], [1.8, 0.1]),  # over a box on the bottom edge
        ([[0.85, 1.15, 0.3, 0.7], [1.4, 1.6, 0.0, 0.35]], [0.1, 0.5], [1.9, 0.1]),  # both
        ([[0.8, 1.2, 0.3, 0.7]], [0.78, 0.5], [1.5, 0.5]),  # from within the clearance
    ],
)
def test_a_route_round_the_boxes_keeps_the_clearance_in_the_domain(boxes, a, b):
    sealed = sealed_to_edges(np.array(boxes), BOUNDS)
    clearance = 0.05
    route = Router(sealed, BOUNDS, clearance).route(np.array(a), np.array(b))
    np.testing.assert_array_equal(route[[0, -1]], [a, b])
    assert len(route) > 2 and BOUNDS.contains(route[:, 0], route[:, 1]).all()
    line, shape = shapely.LineString(route), boxes_shape(sealed)
    straight = np.linalg.norm(np.subtract(b, a))
    assert straight < line.length < 3 * straight
    near_ends = shapely.distance(shapely.points([a, b]), shape).min() < clearance
    if near_ends:  # the route leaves a start within the clearance straight away from the box
        assert not line.crosses(shape) and not line.within(shape)
    else:
        assert shapely.distance(line, shape) >= clearance - 1e-9


def test_no_way_round_leaves_the_leg_straight():
    wall = sealed_to_edges(np.array([[0.9, 1.1, 0.0, 1.0]]), BOUNDS)  # edge to edge
    route = Router(wall, BOUNDS, 0.05).route(np.array([0.5, 0.5]), np.array([1.5, 0.5]))
    np.testing.assert_array_equal(route, [[0.5, 0.5], [1.5, 0.5]])


def test_too_many_boxes_leave_the_legs_to_the_nlp():
    x = np.linspace(0.05, 1.9, MAX_BOXES + 1)
    many = np.column_stack([x, x + 0.01, np.full_like(x, 0.45), np.full_like(x, 0.55)])
    route = Router(many, BOUNDS, 0.01).route(np.array([0.0, 0.5]), np.array([2.0, 0.5]))
    assert len(route) == 2
