import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from robogonio.frames import (
    cartesian_from_spherical,
    check_transform,
    invert_transform,
    look_at,
    pq_from_transform,
    rotation_angle_between,
    spherical_basis,
    spherical_from_cartesian,
    transform_from_pq,
    transform_from_rotation,
    transform_points,
    translation,
)

TOL = 1e-12


def random_transforms(rng, n):
    R = Rotation.random(n, random_state=rng).as_matrix()
    return transform_from_rotation(R, rng.uniform(-500, 500, (n, 3)))


def test_invert_twice_is_identity_and_inverse_composes_to_identity(rng):
    T = random_transforms(rng, 50)
    np.testing.assert_allclose(invert_transform(invert_transform(T)), T, atol=1e-9)
    np.testing.assert_allclose(
        T @ invert_transform(T), np.broadcast_to(np.eye(4), T.shape), atol=1e-9
    )
    np.testing.assert_allclose(invert_transform(T), np.linalg.inv(T), atol=1e-9)


def test_transform_points_matches_rotation_then_translation(rng):
    R = Rotation.random(random_state=rng)
    t = np.array([10.0, -20.0, 30.0])
    p = rng.normal(size=(7, 3))
    T = transform_from_rotation(R, t)
    np.testing.assert_allclose(transform_points(T, p), R.apply(p) + t, atol=TOL * 1e3)


def test_composition_reads_as_names(rng):
    cam2flange, flange2base = random_transforms(rng, 2)
    p_cam = np.array([1.0, 2.0, 3.0])
    cam2base = flange2base @ cam2flange
    np.testing.assert_allclose(
        transform_points(cam2base, p_cam),
        transform_points(flange2base, transform_points(cam2flange, p_cam)),
    )


@pytest.mark.parametrize(
    ("bad", "message"),
    [
        (np.eye(3), "shape"),
        (np.diag([1.0, 1.0, -1.0, 1.0]), "reflection"),
        (np.diag([2.0, 1.0, 1.0, 1.0]), "orthonormal"),
        (np.full((4, 4), np.nan), "non-finite"),
        (np.vstack([np.eye(4)[:3], [1.0, 0, 0, 1]]), "last row"),
    ],
)
def test_check_transform_names_the_problem(bad, message):
    with pytest.raises(ValueError, match=message):
        check_transform(bad, "cam2flange")
    with pytest.raises(ValueError, match="cam2flange"):
        check_transform(bad, "cam2flange")


def test_inputs_are_not_mutated(rng):
    T = random_transforms(rng, 3)
    before = T.copy()
    invert_transform(T)
    pq_from_transform(T)
    np.testing.assert_array_equal(T, before)


def test_pq_round_trip_and_canonical_scalar(rng):
    T = random_transforms(rng, 20)
    p, q = pq_from_transform(T)
    assert np.all(q[:, 3] >= 0)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(transform_from_pq(p, q), T, atol=1e-9)
    with pytest.raises(ValueError, match="zero norm"):
        transform_from_pq([0, 0, 0], [0, 0, 0, 0])


def test_spherical_known_values_and_round_trip(rng):
    np.testing.assert_allclose(cartesian_from_spherical(2.0, 0.0, 1.0), [0, 0, 2.0], atol=TOL)
    np.testing.assert_allclose(
        cartesian_from_spherical(1.0, np.pi / 2, np.pi / 2), [0, 1, 0], atol=TOL
    )
    np.testing.assert_allclose(cartesian_from_spherical(1.0, np.pi / 2, 0.0), [1, 0, 0], atol=TOL)
    r = rng.uniform(1, 100, 100)
    th = rng.uniform(0.01, np.pi - 0.01, 100)
    ph = rng.uniform(-np.pi + 0.01, np.pi, 100)
    r2, th2, ph2 = spherical_from_cartesian(cartesian_from_spherical(r, th, ph))
    np.testing.assert_allclose(np.stack([r2, th2, ph2]), np.stack([r, th, ph]), atol=1e-12)


def test_spherical_basis_is_right_handed_and_matches_derivatives(rng):
    th = rng.uniform(0.1, 3.0, 30)
    ph = rng.uniform(-3.0, 3.0, 30)
    e_r, e_t, e_p = spherical_basis(th, ph)
    np.testing.assert_allclose(np.cross(e_r, e_t), e_p, atol=1e-12)
    h = 1e-6
    d_th = (cartesian_from_spherical(1, th + h, ph) - cartesian_from_spherical(1, th - h, ph)) / (
        2 * h
    )
    d_ph = (cartesian_from_spherical(1, th, ph + h) - cartesian_from_spherical(1, th, ph - h)) / (
        2 * h
    )
    np.testing.assert_allclose(e_t, d_th, atol=1e-8)
    np.testing.assert_allclose(e_p, d_ph / np.sin(th)[:, None], atol=1e-8)


def test_look_at_points_optical_axis_at_target(rng):
    eye = rng.uniform(-500, 500, (20, 3))
    target = rng.uniform(-50, 50, (20, 3))
    T = look_at(eye, target, down=[0.0, 0.0, -1.0])
    check_transform(T)
    # The target lies on the +z axis of the camera, in front of it.
    p_cam = transform_points(invert_transform(T), target)
    np.testing.assert_allclose(p_cam[:, :2], 0.0, atol=1e-9)
    assert np.all(p_cam[:, 2] > 0)
    # World "down" appears with a positive image-y component (image down).
    assert np.all(T[:, :3, 1] @ np.array([0, 0, -1.0]) > 0)


def test_look_at_degenerate_inputs():
    with pytest.raises(ValueError, match="coincide"):
        look_at([1, 2, 3], [1, 2, 3], [0, 0, -1])
    with pytest.raises(ValueError, match="parallel"):
        look_at([0, 0, 10], [0, 0, 0], [0, 0, -1])


def test_translation_and_rotation_angle():
    T = translation([1.0, 2.0, 3.0])
    np.testing.assert_allclose(transform_points(T, [0, 0, 0]), [1, 2, 3])
    Ra = transform_from_rotation(Rotation.from_euler("z", 0.3))
    assert rotation_angle_between(np.eye(4), Ra) == pytest.approx(0.3)


def test_rotation_angle_between_keeps_tiny_angles():
    # Independent construction: Rodrigues' formula about an oblique axis.
    axis = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    Kx = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    for ang in (1e-8, 1e-5, 0.7, 3.0):
        R = np.eye(3) + np.sin(ang) * Kx + (1 - np.cos(ang)) * Kx @ Kx
        T = np.eye(4)
        T[:3, :3] = R
        base = transform_from_rotation(Rotation.from_euler("xyz", [0.3, -0.2, 1.1]))
        got = rotation_angle_between(base, base @ T)
        assert got == pytest.approx(ang, rel=1e-6)
    batch = rotation_angle_between(np.broadcast_to(np.eye(4), (2, 3, 4, 4)), np.eye(4))
    assert batch.shape == (2, 3) and np.all(batch == 0)


def test_rotate_about_z_against_scipy(rng):
    from robogonio.frames import rotate_about_z

    v = rng.normal(size=(5, 3))
    a = rng.uniform(-np.pi, np.pi, 5)
    want = np.array([Rotation.from_euler("z", ai).apply(vi) for ai, vi in zip(a, v, strict=True)])
    np.testing.assert_allclose(rotate_about_z(v, a), want, atol=1e-12)
    np.testing.assert_allclose(rotate_about_z([1.0, 0, 0], np.pi / 2), [0, 1, 0], atol=1e-12)
