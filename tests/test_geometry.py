"""Frames and the grid: round trips and the anchor convention (hypothesis)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from wayhome_prep.geometry import (
    agent_from_pixel,
    agent_from_world,
    box_corners,
    in_grid,
    pixel_from_agent,
    pixel_index,
    world_from_agent,
    wrap_angle,
)

coord = st.floats(-1e4, 1e4, allow_nan=False)
angle = st.floats(-10, 10, allow_nan=False)
ppm = st.floats(0.25, 8.0)


@settings(max_examples=200, deadline=None)
@given(coord, coord, angle, coord, coord, ppm, st.floats(0, 255), st.floats(0, 255))
def test_world_agent_pixel_round_trip(ox, oy, heading, x, y, p, r0, c0):
    origin = np.array([ox, oy])
    world = np.array([[x, y]])
    agent = agent_from_world(world, origin, heading)
    rc = pixel_from_agent(agent, p, (r0, c0))
    back = world_from_agent(agent_from_pixel(rc, p, (r0, c0)), origin, heading)
    np.testing.assert_allclose(back, world, atol=1e-6 * (1 + abs(x) + abs(y) + abs(ox) + abs(oy)))


@given(coord, coord, angle, ppm)
def test_origin_lands_on_anchor_pixel_centre(ox, oy, heading, p):
    rc = pixel_from_agent(agent_from_world(np.array([ox, oy]), np.array([ox, oy]), heading), p, (128.0, 64.0))
    np.testing.assert_allclose(rc, [128.0, 64.0])
    assert pixel_index(rc).tolist() == [128, 64]


def test_axes_and_pixel_cells():
    # +x (ahead) goes right (+col), +y (left) goes up (-row)
    np.testing.assert_allclose(pixel_from_agent(np.array([[1.0, 0.0], [0.0, 1.0]]), 2.0, (10, 20)),
                               [[10, 22], [8, 20]])
    # pixel (r, c) covers [r - 1/2, r + 1/2): the boundary belongs to the next pixel
    assert pixel_index(np.array([0.49, -0.5])).tolist() == [0, 0]
    assert pixel_index(np.array([0.5, -0.51])).tolist() == [1, -1]
    assert in_grid(np.array([[-0.5, 0], [255.49, 255.49], [255.5, 0], [-0.51, 3]]), 256, 256).tolist() == [
        True, True, False, False]


@given(angle)
def test_wrap_angle_range(a):
    w = float(wrap_angle(a))
    assert -np.pi <= w < np.pi
    assert np.isclose(np.cos(w), np.cos(a)) and np.isclose(np.sin(w), np.sin(a))


def test_box_corners():
    c = box_corners(np.array([1.0, 2.0]), np.pi / 2, 4.0, 2.0)
    np.testing.assert_allclose(c, [[0, 4], [2, 4], [2, 0], [0, 0]], atol=1e-12)
