"""Obstacle primitives and compliance constraints: distances and gradients, checked numerically."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosmos.control import geometry as G
from cosmos.control import shapes
from cosmos.control._avoid import nearest_on_segment
from cosmos.errors import ArgumentError

R_BOX = np.array([[math.cos(0.5), -math.sin(0.5), 0.0], [math.sin(0.5), math.cos(0.5), 0.0],
                  [0.0, 0.0, 1.0]])

OBSTACLES = {
    "sphere": shapes.obstacle_row("sphere", (0.5, 0.1, 0.4), radius=0.05),
    "cylinder": shapes.obstacle_row("cylinder", (0.55, 0.0, 0.0), axis=(0, 0, 2), radius=0.04,
                                    length=0.8),
    "box": shapes.obstacle_row("box", (0.6, -0.2, 0.1), size=(0.2, 0.3, 0.1), rotation=R_BOX),
    "cone": shapes.obstacle_row("cone", (0.5, 0.0, 0.6), axis=(0, 0, -1),
                                angle=math.radians(20), length=0.3),
    "plane": shapes.obstacle_row("plane", (0.0, 0.0, 0.05), axis=(0, 0, 1)),
}


def inside_by_definition(kind, row, p):
    """Membership from the primitives' definitions, independent of the distance code."""
    o, a = row[shapes.ORIGIN], row[shapes.AXIS]
    d = p - o
    if kind == "sphere":
        return np.linalg.norm(d) < row[shapes.RADIUS]
    if kind == "plane":
        return d @ a < 0
    h = d @ a
    r = np.linalg.norm(d - h * a)
    if kind == "cylinder":
        return 0 < h < row[shapes.LENGTH] and r < row[shapes.RADIUS]
    if kind == "cone":
        return 0 < h < row[shapes.LENGTH] and r < h * math.tan(row[shapes.ANGLE])
    local = R_BOX.T @ d
    return bool(np.all(np.abs(local) < row[shapes.HALF]))


@pytest.mark.parametrize("kind", list(OBSTACLES))
def test_distance_sign_and_gradient(kind):
    row = OBSTACLES[kind]
    rng = np.random.default_rng(3)
    centre = row[shapes.ORIGIN] + (0.15 * row[shapes.AXIS] if kind in ("cylinder", "cone")
                                   else 0.0)
    checked = 0
    for _ in range(400):
        p = centre + rng.uniform(-0.35, 0.35, 3)
        d, normal = G.signed_distance(row, p)
        assert (d < 0) == inside_by_definition(kind, row, p) or abs(d) < 1e-9
        assert np.linalg.norm(normal) == pytest.approx(1.0)
        # The gradient of the distance is the normal, where the distance is smooth.
        eps = 1e-6
        numeric = np.array([(G.signed_distance(row, p + eps * e)[0]
                             - G.signed_distance(row, p - eps * e)[0]) / (2 * eps)
                            for e in np.eye(3)])
        if np.linalg.norm(numeric) > 0.999:  # (not on a ridge, where it is not smooth)
            assert np.allclose(numeric, normal, atol=1e-4)
            checked += 1
        # Outside, stepping back along the normal by the distance reaches the surface.
        if d > 1e-6:
            surface = p - d * normal
            assert abs(G.signed_distance(row, surface)[0]) < 1e-9
    assert checked > 300


def test_nearest_point_of_a_segment_is_the_true_minimum():
    rng = np.random.default_rng(4)
    for row in OBSTACLES.values():
        for _ in range(20):
            a, b = rng.uniform(-0.2, 0.9, 3), rng.uniform(-0.2, 0.9, 3)
            d, s = nearest_on_segment(row, a, b, np.zeros(3))
            dense = min(G.signed_distance(row, a + t * (b - a))[0]
                        for t in np.linspace(0, 1, 2001))
            assert d == pytest.approx(dense, abs=2e-4)  # the search is good to 0.2 mm here
            assert 0.0 <= s <= 1.0


def box_distances(row, points):
    """Signed distances (k,) [m] of ``points`` (k, 3) to a box row, from the box's definition
    (outside: the length of the excess over the half sizes; inside: minus the least depth)."""
    local = np.abs((points - row[shapes.ORIGIN]) @ R_BOX) - row[shapes.HALF]
    outside = np.linalg.norm(np.maximum(local, 0.0), axis=1)
    return np.where(outside > 0.0, outside, np.max(local, axis=1))


def test_the_box_distance_of_the_test_is_the_kernel_s():
    rng = np.random.default_rng(12)
    row = OBSTACLES["box"]
    points = row[shapes.ORIGIN] + rng.uniform(-0.15, 0.15, (200, 3))
    expected = [G.signed_distance(row, p)[0] for p in points]
    assert np.allclose(box_distances(row, points), expected, atol=1e-12)
    assert 20 < np.count_nonzero(np.array(expected) < 0) < 180


def test_a_segment_nearest_to_a_box_is_found_exactly():
    """The box's closed form (no search) gives the least distance along the segment."""
    rng = np.random.default_rng(11)
    row = OBSTACLES["box"]
    met = 0
    for _ in range(300):
        a, b = rng.uniform(-0.2, 1.2, 3) - [0, 0.6, 0.4], rng.uniform(-0.2, 1.2, 3) - [0, 0.6, 0.4]
        if rng.random() < 0.2:
            b[:2] = a[:2]  # parallel to faces: flat pieces of the distance
        d, s = nearest_on_segment(row, a, b, np.zeros(3))
        dense = box_distances(row, a + np.linspace(0, 1, 20001)[:, None] * (b - a))
        if min(dense) <= 0.0:
            met += 1  # it meets the box: the signed search, as before
            assert d == pytest.approx(min(dense), abs=2e-4)
            continue
        assert d == pytest.approx(min(dense), abs=1e-7)  # exact, not searched
        assert d == pytest.approx(G.signed_distance(row, a + s * (b - a))[0], abs=1e-12)
    assert 10 < met < 290


def test_shifts_move_the_origin_on_a_quintic():
    row = shapes.obstacle_row("sphere", (0.5, 0.0, 0.4), radius=0.05)
    row[shapes.SHIFT_FROM] = (0.5, 0.0, 0.4)
    row[shapes.SHIFT_TO] = (0.5, -0.2, 0.4)
    row[shapes.SHIFT_START], row[shapes.SHIFT_TIME] = 1.0, 4.0
    for t, y in [(0.0, 0.0), (1.0, 0.0), (3.0, -0.1), (5.0, -0.2), (9.0, -0.2)]:
        G.place(row, t)
        assert row[shapes.ORIGIN][1] == pytest.approx(y)


@pytest.mark.parametrize("kind, kwargs, words", [
    ("sphere", {"radius": 0.0}, "radius: expected a finite number > 0"),
    ("cylinder", {"radius": 0.1, "length": -1.0}, "length"),
    ("box", {"size": (0.1, 0.0, 0.1)}, "size: expected three sizes > 0"),
    ("cone", {"angle": math.pi / 2, "length": 0.2}, "half angle below 90"),
    ("plane", {"axis": (0, 0, 0)}, "axis: expected a direction of non-zero length"),
    ("torus", {}, "kind: expected one of"),
])
def test_bad_obstacles_are_refused(kind, kwargs, words):
    with pytest.raises(ArgumentError, match=words):
        shapes.obstacle_row(kind, (0, 0, 0), **kwargs)


def constrained(row, x, v=(0.0, 0.0, 0.0)):
    nearest, projector, curvature = np.zeros(3), np.zeros((3, 3)), np.zeros(3)
    G.constrain(row, np.asarray(x, float), np.asarray(v, float), nearest, projector, curvature)
    return nearest, projector, curvature


def test_constraints_give_the_nearest_point_and_the_normal_directions():
    line = shapes.constraint_row("line", (0.5, 0, 0.4), (0, 2, 0))
    near, P, _ = constrained(line, (0.6, 0.3, 0.5))
    assert np.allclose(near, (0.5, 0.3, 0.4)) and np.allclose(P, np.diag([1, 0, 1]))
    plane = shapes.constraint_row("plane", (0, 0, 0.4), (0, 0, 1))
    near, P, _ = constrained(plane, (0.6, 0.3, 0.5))
    assert np.allclose(near, (0.6, 0.3, 0.4)) and np.allclose(P, np.diag([0, 0, 1]))
    circle = shapes.constraint_row("circle", (0.5, 0, 0.4), (0, 0, 1), 0.1)
    near, P, curvature = constrained(circle, (0.8, 0.0, 0.45), (0.0, 0.2, 0.1))
    assert np.allclose(near, (0.6, 0.0, 0.4)) and np.allclose(P, np.diag([1, 0, 1]))
    assert np.allclose(curvature, (-0.2**2 / 0.1, 0, 0))  # v_t^2 / r towards the centre
    sphere = shapes.constraint_row("sphere", (0.5, 0, 0.4), radius=0.1)
    near, P, curvature = constrained(sphere, (0.5, 0.3, 0.4), (0.1, 0.05, 0.0))
    assert np.allclose(near, (0.5, 0.1, 0.4)) and np.allclose(P, np.diag([0, 1, 0]))
    assert np.allclose(curvature, (0, -0.1**2 / 0.1, 0))


def test_bad_constraints_are_refused():
    with pytest.raises(ArgumentError, match="direction"):
        shapes.constraint_row("line", (0, 0, 0), (0, 0, 0))
    with pytest.raises(ArgumentError, match="radius"):
        shapes.constraint_row("circle", (0, 0, 0), (0, 0, 1), 0.0)
