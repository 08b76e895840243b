"""The snake model of section 2 against an independent numeric model."""

from __future__ import annotations

from math import comb

import numpy as np
import pytest
from hybridkit_snake import SnakeRobot
from hybridkit_snake.robot import (
    SnakeGeometry,
    default_joint_limit,
    snake_mode_space,
    wheel_contact_bend,
)
from reference import constraint_matrices, forward_kinematics

from hybridkit import CommonSupportGuard, CompilationCache, SupportPolygonGuard, evaluate_mode
from hybridkit.errors import ParameterError


@pytest.mark.parametrize("n", range(4, 13))
def test_mode_count_is_eq_4(n):
    space = snake_mode_space(n)  # what SnakeRobot(n).modes is, without compiling each model
    assert space.count == sum(comb(n - 1, j) for j in range(3, n))
    assert len(list(space)) == space.count
    assert space.mode(1).label == "grounded " + ",".join(str(link) for link in range(2, n + 1))


def test_paper_mode_counts_and_numbering(snake6):
    assert snake6.modes == snake_mode_space(6)
    assert snake6.modes.count == 16
    assert snake6.grounded_links(snake6.modes.mode(1)) == (2, 3, 4, 5, 6)
    assert snake6.grounded_links(snake6.modes.mode(16)) == (4, 5, 6)
    assert snake6.mode_of([2, 4, 5, 6]).number == 5


@pytest.mark.parametrize("n", [4, 6, 9, 12])
def test_constraint_matrices_match_finite_differences(n):
    robot = SnakeRobot(n)
    rng = np.random.default_rng(n)
    for _ in range(5):
        q = np.concatenate(
            [rng.uniform(-1, 1, 2), rng.uniform(-np.pi, np.pi, 1), rng.uniform(-1.2, 1.2, n - 1)]
        )
        A, B = robot.constraint_matrices(q)
        assert A.shape == (n - 1, 3)
        assert B.shape == (n - 1, n - 1)
        A_ref, B_ref = constraint_matrices(q, n)
        np.testing.assert_allclose(A, A_ref, atol=1e-8)
        np.testing.assert_allclose(B, B_ref, atol=1e-8)


def test_twenty_links():
    robot = SnakeRobot(20)
    assert robot.modes.count == sum(comb(19, j) for j in range(3, 20))
    q = np.concatenate([[0.1, -0.2, 0.3], 0.2 * np.sin(np.arange(19))])
    A_ref, B_ref = constraint_matrices(q, 20)
    A, B = robot.constraint_matrices(q)
    np.testing.assert_allclose(A, A_ref, atol=1e-8)
    np.testing.assert_allclose(B, B_ref, atol=1e-8)


def test_geometry_matches_forward_kinematics(snake6):
    q = np.array([0.2, -0.1, 3.0, 0.4, -0.3, 0.2, 0.5, -0.6])
    joints, axles, cogs, thetas = forward_kinematics(q, 6)
    np.testing.assert_allclose(snake6.joint_positions(q), joints, atol=1e-14)
    np.testing.assert_allclose(snake6.link_centers(q), (joints[:-1] + joints[1:]) / 2, atol=1e-14)
    np.testing.assert_allclose(snake6.center_of_gravity(q), cogs.mean(axis=0), atol=1e-14)
    mode = snake6.mode_of([2, 4, 6])
    contacts = snake6.wheel_contacts(q, mode)
    expected = []
    for link in (2, 4, 6):
        normal = np.array([-np.sin(thetas[link - 1]), np.cos(thetas[link - 1])])
        expected += [axles[link - 1] + 0.043 * normal, axles[link - 1] - 0.043 * normal]
    np.testing.assert_allclose(contacts, np.array(expected), atol=1e-14)


def test_mode_matrices_keep_the_grounded_rows(snake6):
    q = np.array([0.0, 0.0, 3.0, 0.4, -0.3, 0.2, 0.5, -0.6])
    A, B = snake6.constraint_matrices(q)
    A_t, B_t = snake6.mode_matrices(q, snake6.mode_of([3, 5, 6]))
    np.testing.assert_array_equal(A_t, A[[1, 3, 4]])
    np.testing.assert_array_equal(B_t, B[[1, 3, 4]])


def test_support_polygon_guards_on_a_straight_snake(snake6):
    """Straight along -x: wheels on y = +-l_w, axles at x = -(i - 1) 0.176 - 0.088."""
    q = np.array([0.0, 0.0, np.pi, 0, 0, 0, 0, 0])
    cog = snake6.center_of_gravity(q)
    # link i's CoG is at x = -((i - 1) 0.176 + 0.088): their mean is -(0.088 + 2.5 * 0.176)
    assert cog == pytest.approx([-0.528, 0.0], abs=1e-12)
    axle_x = {link: -(link - 1) * 0.176 - 0.088 for link in range(2, 7)}
    flow = SupportPolygonGuard(snake6.model)
    # all wheels: rectangle from axle 2 to axle 6, CoG 0.043 from the long edges
    all_down = evaluate_mode(snake6.model, q, snake6.modes.mode(1))
    assert flow.margin(all_down, 0.0) == pytest.approx(0.043, abs=1e-12)
    # links 4, 5, 6: rectangle from x = -0.616 to -0.968; CoG at -0.528 is outside by 0.088
    rear = evaluate_mode(snake6.model, q, snake6.mode_of([4, 5, 6]))
    assert flow.margin(rear, 0.0) == pytest.approx(-(cog[0] - axle_x[4]), abs=1e-12)
    # eq. (10): {2,3,4} -> {4,5,6} keeps only link 4 grounded: a segment, CoG 0.088 away
    switch = CommonSupportGuard(snake6.model)
    margin = switch.margin(q, 0.0, snake6.mode_of([2, 3, 4]), snake6.mode_of([4, 5, 6]))
    assert margin == pytest.approx(-abs(cog[0] - axle_x[4]), abs=1e-12)
    # {2,3,4,5} -> {3,4,5,6}: common {3,4,5}, rectangle from -0.44 to -0.792: CoG inside,
    # nearest to the long edges at y = +-0.043
    assert switch.margin(
        q, 0.0, snake6.mode_of([2, 3, 4, 5]), snake6.mode_of([3, 4, 5, 6])
    ) == pytest.approx(0.043, abs=1e-12)


def test_printed_initial_condition_is_singular_in_every_mode(snake6):
    q = snake6.configuration([-0.01, -0.01, 3.24], [-np.pi / 6] + [np.pi / 6] * 4)
    determinants = [snake6.determinant(q, m) for m in snake6.modes]
    assert max(abs(d) for d in determinants) < 1e-14


def test_bad_robots_are_refused():
    with pytest.raises(ParameterError, match="n_links must be an integer >= 4, got 3"):
        SnakeRobot(3)
    with pytest.raises(ParameterError, match=r"l_w must be > 0, got -0\.01"):
        SnakeRobot(6, SnakeGeometry(l_w=-0.01))


def wheel_rectangles(robot, q):
    """Each wheel as a rectangle from the paper's layout directly: axle at l_f along the
    link, centres at +-l_w on its normal, the diameter along the link."""
    geometry = robot.geometry
    theta = q[2] + np.concatenate([[0.0], np.cumsum(q[3:])])
    joints = robot.joint_positions(q)
    rectangles = []
    for i in range(1, robot.n_links):  # links 2..n
        e = np.array([np.cos(theta[i]), np.sin(theta[i])])
        n = np.array([-e[1], e[0]])
        axle = joints[i] + geometry.l_f * e
        for sign in (1.0, -1.0):
            c = axle + sign * geometry.l_w * n
            r, h = geometry.wheel_diameter / 2, geometry.wheel_width / 2
            rectangles.append(
                np.array(
                    [c - r * e - h * n, c + r * e - h * n, c + r * e + h * n, c - r * e + h * n]
                )
            )
    return rectangles


def sampled_overlap(first, second, count=200):
    """Whether two rectangles overlap, from points sampled inside the first."""
    s, t = np.meshgrid(np.linspace(0, 1, count), np.linspace(0, 1, 8))
    a, b, _, d = first
    points = a + s.reshape(-1, 1) * (b - a) + t.reshape(-1, 1) * (d - a)
    edges = np.roll(second, -1, axis=0) - second
    cross = edges[None, :, 0] * (points[:, None, 1] - second[None, :, 1]) - edges[None, :, 1] * (
        points[:, None, 0] - second[None, :, 0]
    )
    return bool(np.any(np.all(cross > 0, axis=1) | np.all(cross < 0, axis=1)))


def test_adjacent_wheels_touch_at_the_bend_the_default_limit_stays_short_of():
    robot = SnakeRobot(6, cache=CompilationCache(None))
    bend = wheel_contact_bend(robot.geometry)
    assert np.degrees(bend) == pytest.approx(101.74, abs=0.01)  # 10 mm wheels
    assert default_joint_limit(robot.geometry) == pytest.approx(bend - np.radians(5.0))
    for angle, touching in ((bend - 0.01, False), (bend + 0.03, True)):
        q = np.array([0.0, 0.0, 0.0, 0.0, angle, 0.0, 0.0, 0.0])  # phi_2: links 2 and 3
        rectangles = wheel_rectangles(robot, q)
        independent = any(
            sampled_overlap(a, b) or sampled_overlap(b, a)
            for a in rectangles[0:2]
            for b in rectangles[2:4]
        )
        assert independent == touching
        assert (robot.wheel_clearances(q).min() < 0.0) == touching
        np.testing.assert_allclose(robot.wheel_boxes(q), np.array(rectangles), atol=1e-12)
    assert robot.link_clearances(np.zeros(8)).size == 10  # non-adjacent link pairs of 6
    assert robot.wheel_clearances(np.zeros(8)).size == 4 * 4  # four wheel pairs per joint


def test_the_obstacle_clearance_reaches_the_wheels_outer_face():
    from hybridkit_snake.obstacle import Clearance, MovingObstacle

    robot = SnakeRobot(6, cache=CompilationCache(None))
    q = np.zeros(8)
    axle = robot.joint_positions(q)[2] + np.array([robot.geometry.l_f, 0.0])  # link 3
    outer = robot.geometry.l_w + robot.geometry.wheel_width / 2
    obstacle = MovingObstacle(axle + np.array([0.0, outer + 0.02 + 0.001]), [0.0, 0.0], 0.02)
    assert Clearance(robot, obstacle).clearance(q, 0.0) == pytest.approx(0.001)  # not 0.006


def test_the_wheel_clearance_in_closed_form_is_the_polygon_one():
    from hybridkit_snake.obstacle import Clearance, MovingObstacle

    from hybridkit import convex_clearances

    robot = SnakeRobot(6, cache=CompilationCache(None))
    clearance = Clearance(robot, MovingObstacle([0.0, 0.0], [0.0, 0.0], 0.02))
    rng = np.random.default_rng(11)
    for _ in range(200):
        q = robot.configuration(rng.normal(0.0, 0.2, 3), rng.uniform(-1.5, 1.5, 5))
        point = rng.normal(0.0, 0.3, 2)
        boxes = robot.wheel_boxes(q)
        expected = convex_clearances(boxes, np.broadcast_to(point, (len(boxes), 1, 2))).min()
        got = clearance.wheel_clearance(point, robot.joint_positions(q))
        assert got == pytest.approx(float(expected), abs=1e-12)


def test_the_collision_stop_guard_compiled_and_in_numpy_is_the_independent_clearance():
    # the run's stop guard and its clearance channel evaluate the model's collision
    # bodies; Clearance computes the same gap from the joints, in closed form
    from hybridkit_snake.experiment import GuardChannel
    from hybridkit_snake.obstacle import COLLISION, Clearance, MovingObstacle, collision_guard

    from hybridkit import CompiledGuardMargin

    robot = SnakeRobot(6, cache=CompilationCache(None))
    obstacle = MovingObstacle([-0.3, -0.2], [0.01, 0.008], 0.03)
    reference = Clearance(robot, obstacle)
    guard = collision_guard(robot, obstacle)
    assert guard.name == COLLISION
    compiled = CompiledGuardMargin(robot.model, guard)
    numpy_channel = GuardChannel(guard, reference.clearance)  # no system: numpy
    rng = np.random.default_rng(12)
    contacts = 0
    for _ in range(300):
        q = robot.configuration(rng.normal(0.0, 0.15, 3), rng.uniform(-1.5, 1.5, 5))
        t = float(rng.uniform(0.0, 40.0))
        expected = reference.clearance(q, t)
        kinematics = evaluate_mode(robot.model, q, robot.modes.mode(1))
        assert compiled(q, t=t) == pytest.approx(expected, abs=1e-12)
        assert guard.margin(kinematics, t) == pytest.approx(expected, abs=1e-12)
        assert numpy_channel(q, t) == expected
        contacts += int(expected < 0.0)
    assert contacts > 20  # contacts (the obstacle inside a link or a wheel) were compared
