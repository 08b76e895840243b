"""Collision bodies as boxes as well as capsules: the polygon clearance against a
brute-force reference, the compiled form against numpy, and the declarations checked."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from models import memory_cache

from hybridkit import KinematicModel, SelfCollisionGuard, box_corners, convex_clearances
from hybridkit.errors import ModelDefinitionError
from hybridkit.guards.self_collision import pair_clearances


def inside(point, corners):
    """Whether ``point`` lies in the convex polygon ``corners`` (either orientation)."""
    edges = np.roll(corners, -1, axis=0) - corners
    cross = edges[:, 0] * (point[1] - corners[:, 1]) - edges[:, 1] * (point[0] - corners[:, 0])
    return bool(np.all(cross >= 0) or np.all(cross <= 0))


def brute_force(first, second, count=120):
    """Distance of two rectangles from dense samples of their outlines, negative if a
    sample of either lies inside the other (a lower bound on the overlap's sign)."""

    def outline(corners):
        t = np.linspace(0.0, 1.0, count, endpoint=False)
        nxt = np.roll(corners, -1, axis=0)
        return np.concatenate([a + t[:, None] * (b - a) for a, b in zip(corners, nxt, strict=True)])

    p, q = outline(first), outline(second)
    overlap = any(inside(x, second) for x in p) or any(inside(x, first) for x in q)
    gap = np.linalg.norm(p[:, None, :] - q[None, :, :], axis=2).min()
    return overlap, gap


def random_box(rng):
    start = rng.uniform(-1.0, 1.0, 2)
    end = start + rng.normal(0.0, 0.6, 2)
    return box_corners(start, end, rng.uniform(0.02, 0.3))


def test_box_clearances_match_dense_sampling():
    rng = np.random.default_rng(7)
    seen = {True: 0, False: 0}
    for _ in range(150):
        a, b = random_box(rng), random_box(rng)
        clearance = float(convex_clearances(a, b))
        overlap, gap = brute_force(a, b)
        assert (clearance <= 0.0) == overlap
        if not overlap:
            assert clearance == pytest.approx(gap, abs=0.02)  # the samples' resolution
            assert clearance <= gap + 1e-12  # exact distance: never above a sampled one
        seen[overlap] += 1
    assert min(seen.values()) > 20  # both cases exercised


def test_overlap_depth_is_the_least_separating_translation():
    a = box_corners(np.array([0.0, 0.0]), np.array([1.0, 0.0]), 0.5)
    b = box_corners(np.array([0.7, 0.9]), np.array([1.7, 0.9]), 0.5)  # 0.1 deep in y
    assert float(convex_clearances(a, b)) == pytest.approx(-0.1)
    moved = b - np.array([0.0, -0.1 - 1e-9])  # moved out by that much: just clear
    assert float(convex_clearances(a, moved)) == pytest.approx(0.0, abs=1e-8)


def planar_model(shape_second="box"):
    x, y, theta = sp.symbols("x y theta")
    (a,) = sp.symbols("a", seq=True)
    model = KinematicModel("two-boxes", w=(x, y, theta), phi=(a,))
    model.add_no_slip_constraint("axle", (x, y), (-sp.sin(theta), sp.cos(theta)))
    model.add_no_slip_constraint("second", (x + sp.cos(a), y), (0, 1))
    model.add_no_slip_constraint("third", (x, y + sp.sin(a)), (1, 0))
    model.add_collision_body(
        "left", (x, y), (x + 0.4 * sp.cos(theta), y + 0.4 * sp.sin(theta)), 0.05, shape="box"
    )
    model.add_collision_body(
        "right",
        (x + 0.3, y + 0.2 * sp.sin(a)),
        (x + 0.3, y + 0.2 * sp.sin(a) + 0.3),
        0.04,
        shape=shape_second,
    )
    model.add_collision_body("stick", (x - 0.5, y - 0.5), (x - 0.5, y + 0.5), 0.02, paired=False)
    return model


def test_pairs_boxes_and_unpaired_bodies_declare_what_they_say():
    model = planar_model()
    model.check_pair("stick", "left")
    compiled = model.compile(memory_cache())
    assert compiled.collision_shapes == ("box", "box", "capsule")
    assert compiled.collision_pairs.tolist() == [[0, 1], [0, 2]]  # the stick: only as named
    q = np.array([0.0, 0.0, 0.3, 0.4])
    ends = compiled.unchecked.collision_ends(q)
    clearances = pair_clearances(compiled, ends)
    first = box_corners(ends[0], ends[3], 0.05)
    second = box_corners(ends[1], ends[4], 0.04)
    stick = np.stack([ends[2], ends[5]])
    assert clearances[0] == pytest.approx(float(convex_clearances(first, second)))
    assert clearances[1] == pytest.approx(float(convex_clearances(first, stick)) - 0.02)
    guard = SelfCollisionGuard(compiled)
    assert guard.clearances(q) == pytest.approx(clearances)


def test_bad_shapes_are_refused_by_name():
    x, y, theta = sp.symbols("x y theta")
    (a,) = sp.symbols("a", seq=True)
    model = KinematicModel("bad", w=(x, y, theta), phi=(a,))
    model.add_no_slip_constraint("axle", (x, y), (-sp.sin(theta), sp.cos(theta)))
    model.add_collision_body("round", (x, y), (x, y + 1), 0.1, shape="sphere")
    model.add_collision_body("tall", (x, y, 0), (x, y, 1), 0.1, shape="box")
    model.add_collision_body("wheel", (x, y), (x + 1, y), 0.1, contact="axel")
    model.check_pair("round", "ghost")
    with pytest.raises(ModelDefinitionError) as raised:
        model.compile(memory_cache())
    message = str(raised.value)
    assert "'wheel' has contact='axel', which is not a constraint (declared: ['axle'])" in message
    assert "'round' has shape 'sphere', expected 'capsule' or 'box'" in message
    assert "'tall' is a box in 3 dimensions; boxes are planar" in message
    assert "check_pair('round', 'ghost') names ['ghost']" in message


def test_the_compiled_box_clearance_is_numpy_s():
    from hybridkit.compiled.geometry import body_pair_clearance as plain
    from hybridkit.kernels.compile import compiled as jit

    body_pair_clearance = jit(plain)

    rng = np.random.default_rng(3)
    cores = np.zeros((2, 4, 2))
    for _ in range(200):
        ends = rng.uniform(-1.0, 1.0, (4, 2))  # two bodies: starts, then ends
        radii = rng.uniform(0.01, 0.3, 2)
        box_i, box_j = bool(rng.integers(2)), True
        compiled = body_pair_clearance(ends, 2, 0, 1, radii[0], radii[1], box_i, box_j, cores)
        shapes = ("box" if box_i else "capsule", "box")

        class Model:  # what pair_clearances reads of a compiled model
            collision_body_names = ("a", "b")
            collision_pairs = np.array([[0, 1]])
            collision_radii = radii
            collision_shapes = shapes

        expected = pair_clearances(Model, ends)[0]  # type: ignore[arg-type]
        assert compiled == pytest.approx(expected, abs=1e-12)


def test_a_batch_of_polygons_gives_each_pair_s_clearance_alone():
    """Broadcast batches, boxes against segments and points, and an empty batch: the
    batched clearance (vertices moved to the leading axes) is each pair's own."""
    rng = np.random.default_rng(11)
    boxes = np.stack([random_box(rng) for _ in range(40)]).reshape(8, 5, 4, 2)
    segments = rng.uniform(-1.0, 1.0, (8, 5, 2, 2))
    points = rng.uniform(-1.0, 1.0, (5, 1, 2))  # broadcast over the first axis
    for other in (boxes[:, ::-1], segments, points):
        batched = convex_clearances(boxes, other)
        assert batched.shape == (8, 5)
        alone = np.broadcast_to(other, (8, 5, *other.shape[-2:]))
        for i, j in np.ndindex(8, 5):
            assert batched[i, j] == float(convex_clearances(boxes[i, j], alone[i, j]))
    assert convex_clearances(np.zeros((0, 4, 2)), np.zeros((0, 4, 2))).shape == (0,)
    # a point at a known distance from a box's side
    box = box_corners(np.array([0.0, 0.0]), np.array([1.0, 0.0]), 0.5)
    assert float(convex_clearances(box, np.array([[0.5, 0.8]]))) == pytest.approx(0.3)


def test_one_configuration_s_clearances_are_kept_for_the_next_ask_at_the_same_q():
    """A sample asks the guard (every pair) and the channels (some pairs) at one q: the
    kept clearances answer them, each a copy, and a new q computes afresh (the batch
    path, which keeps nothing, is the reference)."""
    model = planar_model()
    model.check_pair("stick", "left")
    compiled = model.compile(memory_cache())
    first_only = np.array([True, False])
    for q in ([0.0, 0.0, 0.3, 0.4], [0.1, -0.05, 1.2, -0.7], [0.0, 0.0, 0.3, 0.4]):
        ends = compiled.unchecked.collision_ends(np.array(q))
        reference = pair_clearances(compiled, ends[None])[0]
        every = pair_clearances(compiled, ends)
        np.testing.assert_array_equal(every, reference)
        np.testing.assert_array_equal(pair_clearances(compiled, ends, first_only), reference[:1])
        every[:] = np.nan  # the caller's copy, not the kept one
        np.testing.assert_array_equal(pair_clearances(compiled, ends), reference)
