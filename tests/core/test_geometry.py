"""jaxpose.core.rotations, rigid and cameras against scipy (Rotation, linalg.expm, linalg.rq)
and explicit algebra.

float32 results are compared with float64 references: 2e-5 on rotation-matrix entries and unit
quaternions, 1e-3 px on projections of ~500 px, 1e-4 rad on angles away from singularities.
"""

import itertools
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy.spatial.transform import Rotation

from jaxpose.core import _rotation_math as rm
from jaxpose.core import cameras, rigid, rotations

B = 6  # rotations per hypothesis example
ATOL = 2e-5


def _unit_rows(q):
    """Rows of ``q`` with norm < 0.1 become the identity (keeps hypothesis from filtering)."""
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(n < 0.1, np.array([1.0, 0, 0, 0]), q)


quats = hnp.arrays(np.float64, (B, 4), elements=st.floats(-1, 1)).map(_unit_rows)
vectors = hnp.arrays(np.float64, (B, 3), elements=st.floats(-10, 10))
rotvecs = hnp.arrays(np.float64, (B, 3), elements=st.floats(-1.8, 1.8)).filter(
    lambda v: np.all(np.linalg.norm(v, axis=-1) < 3.1)
)
seeds = st.integers(0, 2**31 - 1)
HALF_TURNS = np.array(
    [[0.0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [0, 1, 1, 0], [1, 0, 0, 0], [0, 0, 1, 1]]
)


def _rot(q):
    return Rotation.from_quat(np.asarray(q, np.float64), scalar_first=True)


def _close_up_to_sign(a, b, atol=ATOL):
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    err = np.minimum(np.abs(a - b).max(-1), np.abs(a + b).max(-1))
    assert err.max() < atol, err


def _random_rotations(seed, n=B):
    return Rotation.random(n, random_state=seed)


# ----------------------------------------------------------------------------- quaternions


@given(quats)
@example(HALF_TURNS)
def test_quat_matrix_round_trip_matches_scipy(q):
    ref = _rot(q)
    np.testing.assert_allclose(rotations.quat_to_matrix(q), ref.as_matrix(), atol=ATOL)
    back = rotations.matrix_to_quat(ref.as_matrix())
    assert np.all(np.asarray(back)[:, 0] >= 0)
    _close_up_to_sign(back, ref.as_quat(canonical=True, scalar_first=True))
    np.testing.assert_allclose(np.linalg.norm(back, axis=-1), 1.0, atol=1e-6)


@given(quats, quats)
def test_product_is_composition_and_conjugate_is_inverse(p, q):
    np.testing.assert_allclose(
        rotations.quat_to_matrix(rotations.quat_multiply(p, q)),
        (_rot(p) * _rot(q)).as_matrix(),
        atol=ATOL,
    )
    np.testing.assert_allclose(
        rotations.quat_to_matrix(rotations.quat_conjugate(q)), _rot(q).inv().as_matrix(), atol=ATOL
    )
    # Broadcasting a batch against a single quaternion.
    np.testing.assert_allclose(
        rotations.quat_multiply(p, q[0]),
        rotations.quat_multiply(p, np.broadcast_to(q[0], p.shape)),
        atol=1e-6,
    )


@given(quats, vectors)
def test_rotate_vectors_matches_scipy(q, v):
    np.testing.assert_allclose(rotations.quat_rotate(q, v), _rot(q).apply(v), atol=1e-4, rtol=1e-5)


@given(quats)
def test_normalize_and_canonical(q):
    n = rotations.quat_normalize(3.0 * q)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-6)
    c = np.asarray(rotations.quat_canonical(n))
    assert np.all(c[:, 0] >= 0)
    _close_up_to_sign(c, q / np.linalg.norm(q, axis=-1, keepdims=True), atol=1e-6)


@given(rotvecs)
@example(np.zeros((B, 3)))
@example(np.full((B, 3), 1e-5))
def test_exp_log_axis_angle_match_scipy(v):
    ref = Rotation.from_rotvec(v)
    q = rotations.quat_exp(v)
    _close_up_to_sign(q, ref.as_quat(scalar_first=True))
    np.testing.assert_allclose(rotations.quat_log(q), ref.as_rotvec(), atol=5e-5)
    np.testing.assert_allclose(rotations.quat_log(-2.0 * np.asarray(q)), ref.as_rotvec(), atol=5e-5)
    axis, angle = rotations.quat_to_axis_angle(q)
    np.testing.assert_allclose(angle, ref.magnitude(), atol=5e-5)
    np.testing.assert_allclose(np.linalg.norm(axis, axis=-1), 1.0, atol=1e-6)
    big = ref.magnitude() > 1e-3
    np.testing.assert_allclose(
        np.asarray(axis)[big], v[big] / ref.magnitude()[big, None], atol=1e-4
    )
    _close_up_to_sign(rotations.quat_from_axis_angle(np.asarray(axis) * 5.0, angle), q)


def test_from_axis_angle_matches_scipy_for_large_and_negative_angles():
    axis = np.array([[1.0, 2, 3], [0, 0, -1], [1, 0, 0]])
    angle = np.array([-2.5, 7.0, 4.0])
    ref = Rotation.from_rotvec(axis / np.linalg.norm(axis, axis=-1, keepdims=True) * angle[:, None])
    np.testing.assert_allclose(
        rotations.quat_to_matrix(rotations.quat_from_axis_angle(axis, angle)),
        ref.as_matrix(),
        atol=ATOL,
    )


@given(quats, quats)
@example(HALF_TURNS, HALF_TURNS)
def test_geodesic_angle_matches_scipy(p, q):
    ref = (_rot(p).inv() * _rot(q)).magnitude()
    np.testing.assert_allclose(
        rotations.quat_angle(p, q), ref, atol=1e-3
    )  # sqrt-like near 0 in f32
    np.testing.assert_allclose(
        rotations.quat_angle(p, -3.0 * q), rotations.quat_angle(p, q), atol=1e-6
    )
    far = ref > 0.05
    np.testing.assert_allclose(np.asarray(rotations.quat_angle(p, q))[far], ref[far], atol=1e-5)


@given(seeds, st.floats(0.05, 1.0))
def test_weighted_mean_matches_scipy(seed, spread):
    rng = np.random.default_rng(seed)
    base = _random_rotations(seed, 1)
    samples = base * Rotation.from_rotvec(spread * rng.normal(size=(B, 3)))
    q = samples.as_quat(scalar_first=True) * rng.choice([-1.0, 1.0], size=(B, 1))
    w = rng.uniform(0.0, 1.0, size=B)
    ref = samples.mean(weights=w)
    mean = rotations.quat_mean(q, w)
    assert float(rotations.quat_angle(mean, ref.as_quat(scalar_first=True))) < 1e-3
    assert float(np.asarray(mean)[0]) >= 0
    # Unweighted, and batched over leading dims.
    stacked = rotations.quat_mean(np.stack([q, q[::-1]]), None)
    ref0 = samples.mean().as_quat(scalar_first=True)
    assert np.all(np.asarray(rotations.quat_angle(stacked, ref0)) < 1e-3)


# ----------------------------------------------------------------------------- Euler angles

ORDERS = ["".join(p) for p in itertools.permutations("xyz")] + [
    a + b + a for a in "xyz" for b in "xyz" if a != b
]
ALL_ORDERS = [o.upper() for o in ORDERS] + ORDERS
euler_angles = hnp.arrays(np.float64, (B, 3), elements=st.floats(-np.pi, np.pi))


def test_euler_orders_are_the_24_scipy_orders():
    assert sorted(rotations.EULER_ORDERS) == sorted(ALL_ORDERS)


@pytest.mark.filterwarnings("ignore:Gimbal lock detected")
@pytest.mark.parametrize("order", ALL_ORDERS)
@settings(max_examples=8)
@given(angles=euler_angles)
def test_euler_round_trips_match_scipy(order, angles):
    ref = Rotation.from_euler(order, angles)
    np.testing.assert_allclose(rotations.euler_to_matrix(angles, order), ref.as_matrix(), atol=ATOL)
    _close_up_to_sign(rotations.euler_to_quat(angles, order), ref.as_quat(scalar_first=True))
    mine = np.asarray(rotations.matrix_to_euler(ref.as_matrix(), order), np.float64)
    np.testing.assert_allclose(
        Rotation.from_euler(order, mine).as_matrix(), ref.as_matrix(), atol=5e-5
    )
    # Same angles as scipy away from gimbal lock (mid angle not within 0.01 rad of its limits).
    ref_angles = ref.as_euler(order)
    mid = ref_angles[:, 1]
    tait_bryan = order[0].lower() != order[2].lower()
    lo, hi = (-np.pi / 2, np.pi / 2) if tait_bryan else (0.0, np.pi)
    free = (mid - lo > 0.01) & (hi - mid > 0.01)
    diff = np.angle(np.exp(1j * (mine - ref_angles)))[free]
    assert np.abs(diff).max(initial=0.0) < 1e-3
    deg = np.rad2deg(angles)
    q_deg = rotations.euler_to_quat(deg, order, degrees=True)
    _close_up_to_sign(q_deg, ref.as_quat(scalar_first=True))
    back = np.asarray(rotations.quat_to_euler(q_deg, order, degrees=True), np.float64)
    np.testing.assert_allclose(
        Rotation.from_euler(order, back, degrees=True).as_matrix(), ref.as_matrix(), atol=5e-5
    )


@pytest.mark.parametrize("order", ["XYZ", "zxy", "ZYZ", "xzx"])
def test_euler_gimbal_lock_round_trip(order):
    tait_bryan = order[0].lower() != order[2].lower()
    mids = [np.pi / 2, -np.pi / 2] if tait_bryan else [0.0, np.pi]
    angles = np.array([[0.3, m, -0.8] for m in mids] + [[-2.0, m, 1.1] for m in mids])
    ref = Rotation.from_euler(order, angles).as_matrix()
    mine = np.asarray(rotations.matrix_to_euler(ref, order), np.float64)
    np.testing.assert_allclose(Rotation.from_euler(order, mine).as_matrix(), ref, atol=5e-5)
    np.testing.assert_allclose(mine[:, 2], 0.0, atol=1e-6)  # third angle set to 0, as scipy


def test_bvh_zxy_channels_in_degrees():
    """A BVH ``Zrotation Xrotation Yrotation`` triple is the intrinsic ZXY order."""
    deg = np.array([30.0, -45.0, 60.0])
    rz, rx, ry = (
        Rotation.from_euler(a, d, degrees=True).as_matrix() for a, d in zip("zxy", deg, strict=True)
    )
    np.testing.assert_allclose(
        rotations.euler_to_matrix(deg, "ZXY", degrees=True), rz @ rx @ ry, atol=ATOL
    )
    np.testing.assert_allclose(
        rotations.matrix_to_euler(rz @ rx @ ry, "ZXY", degrees=True), deg, atol=1e-3
    )


# ----------------------------------------------------------------------------- SE(3), SE(2)

twists = hnp.arrays(np.float64, (B, 6), elements=st.floats(-1.5, 1.5)).filter(
    lambda x: np.all(np.linalg.norm(x[:, 3:], axis=-1) < 3.0)
)
twists2 = hnp.arrays(np.float64, (B, 3), elements=st.floats(-3.0, 3.0))


def _hat3(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def _expm_se3(xi):
    m = np.zeros((4, 4))
    m[:3, :3], m[:3, 3] = _hat3(xi[3:]), xi[:3]
    return scipy.linalg.expm(m)


def _expm_se2(xi):
    return scipy.linalg.expm(np.array([[0, -xi[2], xi[0]], [xi[2], 0, xi[1]], [0, 0, 0]]))


@given(twists, vectors)
@example(np.zeros((B, 6)), np.ones((B, 3)))
@example(np.full((B, 6), 1e-4), np.ones((B, 3)))
def test_se3_exp_log_apply_match_expm(xi, p):
    T = rigid.SE3.exp(xi)
    ref = np.stack([_expm_se3(x) for x in xi])
    np.testing.assert_allclose(T.as_matrix(), ref, atol=5e-5)
    np.testing.assert_allclose(T.log(), xi, atol=2e-4)
    ph = np.concatenate([p, np.ones((B, 1))], -1)
    np.testing.assert_allclose(T.apply(p), np.einsum("bij,bj->bi", ref, ph)[:, :3], atol=5e-4)
    back = rigid.SE3.from_matrix(ref)
    np.testing.assert_allclose(back.as_matrix(), ref, atol=5e-5)
    np.testing.assert_allclose(T.rotation_matrix(), ref[:, :3, :3], atol=5e-5)
    np.testing.assert_allclose(T.translation(), ref[:, :3, 3], atol=5e-5)
    _close_up_to_sign(T.rotation(), Rotation.from_matrix(ref[:, :3, :3]).as_quat(scalar_first=True))


def _assert_group_laws(group, a, b, c, size):
    """Associativity, matrix homomorphism, inverses and identity for ``group.exp`` of tangents."""
    A, Bm, C = group.exp(a), group.exp(b), group.exp(c)
    np.testing.assert_allclose(((A @ Bm) @ C).as_matrix(), (A @ (Bm @ C)).as_matrix(), atol=1e-4)
    np.testing.assert_allclose(
        (A @ Bm).as_matrix(), np.asarray(A.as_matrix()) @ np.asarray(Bm.as_matrix()), atol=1e-4
    )
    eye = np.broadcast_to(np.eye(size), (B, size, size))
    np.testing.assert_allclose((A @ A.inverse()).as_matrix(), eye, atol=1e-5)
    np.testing.assert_allclose((A.inverse() @ A).as_matrix(), eye, atol=1e-5)
    np.testing.assert_allclose((A @ group.identity()).as_matrix(), A.as_matrix(), atol=1e-6)


@given(twists, twists, twists)
def test_se3_group_laws(a, b, c):
    _assert_group_laws(rigid.SE3, a, b, c, 4)
    np.testing.assert_allclose(
        rigid.SE3.identity((2, 3)).as_matrix(), np.broadcast_to(np.eye(4), (2, 3, 4, 4))
    )


def test_se3_from_rotation_and_translation_broadcasts():
    r = _random_rotations(3)
    t = np.arange(3.0 * B).reshape(B, 3)
    T = rigid.SE3.from_rotation_and_translation(2.0 * r.as_quat(scalar_first=True), t)
    np.testing.assert_allclose(T.rotation_matrix(), r.as_matrix(), atol=ATOL)
    shared = rigid.SE3.from_rotation_and_translation(np.array([0.0, 0, 0, 1]), t)
    assert shared.wxyz_xyz.shape == (B, 7)
    np.testing.assert_allclose(shared.apply(np.ones(3)), t + np.array([-1.0, -1, 1]), atol=1e-6)


@given(twists2, hnp.arrays(np.float64, (B, 2), elements=st.floats(-100, 100)))
@example(np.zeros((B, 3)), np.ones((B, 2)))
@example(np.array([[1.0, 2, np.pi - 1e-3]] * B), np.ones((B, 2)))
def test_se2_exp_log_apply_match_expm(xi, p):
    T = rigid.SE2.exp(xi)
    ref = np.stack([_expm_se2(x) for x in xi])
    np.testing.assert_allclose(T.as_matrix(), ref, atol=5e-5)
    np.testing.assert_allclose(T.log(), xi, atol=2e-4)
    ph = np.concatenate([p, np.ones((B, 1))], -1)
    np.testing.assert_allclose(T.apply(p), np.einsum("bij,bj->bi", ref, ph)[:, :2], atol=1e-3)
    np.testing.assert_allclose(rigid.SE2.from_matrix(ref).as_matrix(), ref, atol=5e-5)
    np.testing.assert_allclose(T.rotation(), xi[:, 2], atol=1e-5)
    np.testing.assert_allclose(T.rotation_matrix(), ref[:, :2, :2], atol=5e-5)
    np.testing.assert_allclose(T.translation(), ref[:, :2, 2], atol=5e-5)


@given(twists2, twists2, twists2)
def test_se2_group_laws(a, b, c):
    _assert_group_laws(rigid.SE2, a, b, c, 3)
    T = rigid.SE2.from_rotation_and_translation(a[:, 2], a[:, :2])
    np.testing.assert_allclose(T.apply(np.zeros(2)), a[:, :2], atol=1e-6)
    np.testing.assert_allclose(T.rotation(), a[:, 2], atol=1e-5)


def test_lie_groups_vmap_and_jit():
    xi = np.random.default_rng(0).normal(size=(B, 6))
    p = np.random.default_rng(1).normal(size=(B, 3))
    T = rigid.SE3.exp(xi)
    vm = jax.vmap(lambda t, x: t.apply(x))(T, p)
    np.testing.assert_allclose(vm, T.apply(p), atol=1e-6)
    jitted = jax.jit(lambda x, y: (rigid.SE3.exp(x) @ rigid.SE3.exp(y)).log())(xi, xi[::-1])
    np.testing.assert_allclose(jitted, (T @ rigid.SE3.exp(xi[::-1])).log(), atol=1e-5)
    S = rigid.SE2.exp(xi[:, :3])
    np.testing.assert_allclose(jax.vmap(lambda s: s.log())(S), S.log(), atol=1e-6)


# ----------------------------------------------------------------------------- cameras


def _random_camera(seed):
    rng = np.random.default_rng(seed)
    f = rng.uniform(300, 1000)
    K = np.array(
        [
            [f, rng.uniform(-5, 5), rng.uniform(200, 400)],
            [0, f * rng.uniform(0.9, 1.1), rng.uniform(150, 300)],
            [0, 0, 1],
        ]
    )
    R = _random_rotations(seed, 1).as_matrix()[0]
    t = rng.normal(size=3) * 0.3 + np.array([0, 0, 6.0])
    return K, R, t


def _reference_krt(P):
    """scipy.linalg.rq with the sign normalisation: det(M) > 0, diag(K) > 0, K[2, 2] = 1."""
    if np.linalg.det(P[:, :3]) < 0:
        P = -P
    K, R = scipy.linalg.rq(P[:, :3])
    D = np.diag(np.sign(np.diag(K)))
    K, R = K @ D, D @ R
    t = np.linalg.solve(K, P[:, 3])
    return K / K[2, 2], R, t


@given(seeds, st.floats(-5, 5).filter(lambda s: abs(s) > 0.1))
def test_projection_matrix_round_trip_matches_scipy_rq(seed, scale):
    K, R, t = _random_camera(seed)
    P = K @ np.concatenate([R, t[:, None]], axis=1)
    cam = cameras.PerspectiveCamera.from_projection_matrix(scale * P)
    K_ref, R_ref, t_ref = _reference_krt(scale * P)
    for mine, ref, truth in [(cam.K, K_ref, K), (cam.R, R_ref, R), (cam.t, t_ref, t)]:
        np.testing.assert_allclose(ref, truth, rtol=1e-8, atol=1e-8)
        np.testing.assert_allclose(mine, ref, rtol=1e-4, atol=2e-4)
    np.testing.assert_allclose(np.linalg.det(np.asarray(cam.R, np.float64)), 1.0, atol=1e-5)
    np.testing.assert_allclose(cam.projection_matrix(), P, rtol=1e-4, atol=1e-2)


@given(seeds, hnp.arrays(np.float64, (B, 3), elements=st.floats(-1, 1)))
def test_perspective_project_and_backproject(seed, X):
    K, R, t = _random_camera(seed)
    cam = cameras.PerspectiveCamera(K, R, t)
    P = K @ np.concatenate([R, t[:, None]], axis=1)
    xh = np.concatenate([X, np.ones((B, 1))], -1) @ P.T
    np.testing.assert_allclose(cam.project(X), xh[:, :2] / xh[:, 2:], atol=1e-3, rtol=1e-5)
    np.testing.assert_allclose(cam.depth(X), (X @ R.T + t)[:, 2], atol=1e-5)
    np.testing.assert_allclose(cam.center(), -R.T @ t, atol=1e-5)
    np.testing.assert_allclose(cam.projection_matrix(), P, rtol=1e-5, atol=1e-3)
    origins, d = (np.asarray(a, np.float64) for a in cam.backproject(xh[:, :2] / xh[:, 2:]))
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0, atol=1e-6)
    lam = np.sum((X - origins) * d, axis=-1)
    assert np.all(lam > 0)  # the point is in front, along the ray
    np.testing.assert_allclose(origins + lam[:, None] * d, X, atol=1e-4)


@given(seeds, st.floats(0.1, 10), hnp.arrays(np.float64, (B, 3), elements=st.floats(-5, 5)))
def test_orthographic_project_and_backproject(seed, s, X):
    R = _random_rotations(seed, 1).as_matrix()[0]
    t = np.array([320.0, 240.0])
    cam = cameras.OrthographicCamera(s, R, t)
    np.testing.assert_allclose(cam.project(X), s * (X @ R.T)[:, :2] + t, atol=1e-3, rtol=1e-5)
    origins, d = cam.backproject(cam.project(X))
    depth = np.asarray(cam.depth(X))
    # float32 pixels near u = 320 carry ~3e-5 px of rounding, which back-projection divides by s
    np.testing.assert_allclose(origins + depth[:, None] * np.asarray(d), X, atol=1e-4 / min(s, 1))
    np.testing.assert_allclose(d, np.broadcast_to(R[2], (B, 3)), atol=1e-6)


def test_cameras_batch_under_vmap_and_jit():
    cams = [_random_camera(s) for s in range(4)]
    K, R, t = (np.stack(c) for c in zip(*cams, strict=True))
    batch = cameras.PerspectiveCamera(K, R, t)
    X = np.random.default_rng(0).normal(size=(B, 3)) * 0.5
    pix = jax.vmap(lambda c: c.project(X))(batch)
    for i, (k, r, tt) in enumerate(cams):
        np.testing.assert_allclose(
            pix[i], cameras.PerspectiveCamera(k, r, tt).project(X), atol=1e-4
        )
    np.testing.assert_allclose(
        jax.jit(lambda c, x: c.project(x))(batch, X[:4]),
        jax.vmap(lambda c, x: c.project(x))(batch, X[:4]),
        atol=1e-4,
    )
    decomposed = cameras.PerspectiveCamera.from_projection_matrix(batch.projection_matrix())
    np.testing.assert_allclose(decomposed.K, K, rtol=1e-4, atol=2e-4)


# ----------------------------------------------------------------------------- gradients

_P = np.array([0.5, -1.0, 2.0], np.float32)  # numpy constants: closed over inside jit
_Q_REF = np.array([0.1, 0.9, 0.2, 0.1], np.float32)
_CAM = tuple(a.astype(np.float32) for a in _random_camera(3))


def _se3_bundle(x):
    T = rigid.SE3.exp(x)
    return jnp.concatenate([T.log(), T.apply(_P)])


def _se2_bundle(x):
    return jnp.concatenate([rigid.SE2.exp(x[:3]).log(), rigid.SE2.exp(x[3:]).apply(_P[:2])])


def _so3_bundle(x):
    return jnp.concatenate(
        [rotations.quat_log(rotations.quat_exp(x[:3])), rotations.quat_exp(x[3:])]
    )


def _rotation_bundle(q):
    return jnp.concatenate(
        [
            rotations.quat_to_matrix(q).ravel(),
            rotations.matrix_to_quat(rotations.quat_to_matrix(q)),
            rotations.quat_angle(q, _Q_REF)[None],
            rotations.quat_to_euler(q, "ZXY"),
        ]
    )


def _mean_of_cluster(qs):
    return rotations.quat_mean(qs, np.arange(1.0, B + 1.0))


def _camera_bundle(x):
    K, R, t = _CAM
    points = x[:6].reshape(2, 3)
    return jnp.concatenate(
        [
            cameras.PerspectiveCamera(K, R, x[6:9]).project(points).ravel() / 100.0,
            cameras.OrthographicCamera(2.0, R, t[:2]).project(points).ravel(),
            cameras.PerspectiveCamera(K, R, t).backproject(300.0 + 100.0 * x[9:11]).directions,
        ]
    )


@partial(jax.jit, static_argnums=(0,))
def _jacobian(f, x):
    """Reverse-mode Jacobian of ``f``, ``(out, in)``."""
    return jax.jacrev(f)(x).reshape(-1, x.size)


@partial(jax.jit, static_argnums=(0,))
def _finite_differences(f, x):
    """Central differences (step 1e-3) of ``f``, ``(out, in)``."""
    eps = 1e-3
    steps = eps * jnp.eye(x.size, dtype=x.dtype).reshape((x.size,) + x.shape)
    fd = (jax.vmap(f)(x + steps) - jax.vmap(f)(x - steps)) / (2 * eps)
    return fd.reshape(x.size, -1).T


def _checked_jacobian(f, x):
    """The Jacobian of ``f`` at ``x``, checked finite and against central differences."""
    x = jnp.asarray(x, jnp.float32)
    jac = np.asarray(_jacobian(f, x))
    assert np.all(np.isfinite(jac)), jac
    np.testing.assert_allclose(jac, _finite_differences(f, x), atol=5e-3, rtol=5e-3)
    return jac


_TWIST = np.array([0.3, -0.5, 0.2, 0.6, -0.4, 0.7])


@pytest.mark.parametrize(("f", "n_log"), [(_se3_bundle, 6), (_se2_bundle, 3), (_so3_bundle, 3)])
@pytest.mark.parametrize("scale", [0.0, 1e-4, 0.3, 2.0])
def test_lie_gradients_match_finite_differences_near_identity(f, n_log, scale):
    """Taylor branch (scales 0, 1e-4), closed form (0.3, 2): no NaN, Jacobian = differences,
    and ``log(exp(x)) = x`` has the identity as Jacobian, also at ``x = 0`` exactly."""
    jac = _checked_jacobian(f, scale * _TWIST)
    np.testing.assert_allclose(jac[:n_log, :n_log], np.eye(n_log), atol=1e-4)


def test_rotation_and_camera_gradients_match_finite_differences():
    _checked_jacobian(_rotation_bundle, np.array([0.8, 0.3, -0.4, 0.33]))
    cluster = _random_rotations(0).as_quat(scalar_first=True) * 0.1 + np.array([1.0, 0, 0, 0])
    _checked_jacobian(_mean_of_cluster, cluster)
    x = np.concatenate([[0.1, 0.2, 0.3, -0.4, 0.5, 0.1], _CAM[2], [0.2, -0.3]])
    _checked_jacobian(_camera_bundle, x)


def _identity_terms(x):
    """Functions that are not differentiable at the identity (|.|-like or gimbal lock)."""
    q = rotations.quat_exp(x)
    return jnp.stack(
        [
            rotations.quat_angle(q, np.array([1.0, 0, 0, 0], np.float32)),
            rotations.quat_to_axis_angle(q).angle,
            rotations.quat_to_euler(q, "ZYZ").sum(),
        ]
    )


def test_gradients_are_finite_at_the_identity():
    """A (sub)gradient, not NaN, where the function has a kink."""
    jac = _jacobian(_identity_terms, jnp.zeros(3))
    assert np.all(np.isfinite(jac)), jac


# ----------------------------------------------------------------------------- jit, vmap, compile


def test_public_functions_work_under_jit_and_vmap():
    q = _random_rotations(5).as_quat(scalar_first=True)
    v = np.random.default_rng(2).normal(size=(B, 3))
    np.testing.assert_allclose(
        jax.jit(rotations.quat_rotate)(q, v), rotations.quat_rotate(q, v), atol=1e-6
    )
    np.testing.assert_allclose(
        jax.vmap(rotations.quat_rotate)(q, v), rotations.quat_rotate(q, v), atol=1e-6
    )
    np.testing.assert_allclose(
        jax.jit(lambda m: rotations.matrix_to_euler(m, "ZXY"))(rotations.quat_to_matrix(q)),
        rotations.quat_to_euler(q, "ZXY"),
        atol=1e-5,
    )
    # Value checks are skipped for tracers: a traced zero quaternion does not raise.
    assert jax.jit(rotations.quat_normalize)(jnp.zeros(4)).shape == (4,)


def test_second_call_with_new_data_does_not_retrace():
    q = _random_rotations(7).as_quat(scalar_first=True)
    v = np.ones((B, 3))
    rotations.quat_rotate(q, v)
    before = rm.quat_rotate._cache_size()
    rotations.quat_rotate(-q, 2 * v)
    rotations.quat_to_euler(q, "XYZ")
    n_euler = rm.quat_to_euler._cache_size()
    rotations.quat_to_euler(-q, "XYZ")
    rotations.quat_to_euler(q, "zyz")  # the order is data, not a static argument
    assert rm.quat_rotate._cache_size() == before
    assert rm.quat_to_euler._cache_size() == n_euler


# ----------------------------------------------------------------------------- bad input

_EYE = np.eye(3)
_K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
_BAD = [
    (lambda: rotations.quat_multiply(np.ones(3), np.ones(4)), r"p: expected shape \(\.\.\., 4\)"),
    (lambda: rotations.quat_rotate(np.ones(4), np.ones(4)), r"v: expected shape \(\.\.\., 3\)"),
    (lambda: rotations.quat_normalize(np.zeros((2, 4))), "q: expected nonzero"),
    (lambda: rotations.quat_to_matrix(np.array([1.0, np.nan, 0, 0])), "q: contains NaN"),
    (lambda: rotations.quat_angle(np.ones(4), np.zeros(4)), "q: expected nonzero"),
    (lambda: rotations.matrix_to_quat(2 * _EYE), "R: expected orthonormal"),
    (lambda: rotations.matrix_to_quat(np.diag([1.0, 1, -1])), "R: expected proper rotations"),
    (lambda: rotations.matrix_to_quat(np.eye(4)), r"R: expected shape \(\.\.\., 3, 3\)"),
    (lambda: rotations.euler_to_matrix(np.zeros(3), "XXY"), "order: expected one of"),
    (lambda: rotations.euler_to_matrix(np.zeros(3), "Xyz"), "order: expected one of"),
    (lambda: rotations.matrix_to_euler(_EYE, "abc"), "order: expected one of"),
    (lambda: rotations.euler_to_quat(np.zeros(2), "XYZ"), "angles: expected shape"),
    (lambda: rotations.quat_from_axis_angle(np.zeros(3), 1.0), "axis: expected nonzero"),
    (lambda: rotations.quat_exp(np.ones(4)), "rotvec: expected shape"),
    (lambda: rotations.quat_mean(np.ones(4)), r"q: expected shape \(\.\.\., N, 4\)"),
    (
        lambda: rotations.quat_mean(np.ones((3, 4)), np.array([1.0, -1, 1])),
        "weights: expected non-negative",
    ),
    (lambda: rotations.quat_mean(np.ones((3, 4)), np.zeros(3)), "weights: expected a positive sum"),
    (lambda: rotations.quat_mean(np.ones((3, 4)), np.ones(2)), "weights: expected shape"),
    (lambda: rigid.SE3(np.zeros(7)), "wxyz_xyz: expected a unit-norm"),
    (lambda: rigid.SE3(np.ones(6)), "wxyz_xyz: expected shape"),
    (lambda: rigid.SE3.exp(np.ones(5)), "tangent: expected shape"),
    (lambda: rigid.SE3.from_matrix(np.ones((4, 4))), "matrix: expected orthonormal"),
    (lambda: rigid.SE3.from_matrix(np.eye(4) + np.eye(4, k=-3)), r"matrix: expected the last row"),
    (
        lambda: rigid.SE3.from_rotation_and_translation(np.zeros(4), np.zeros(3)),
        "rotation: expected nonzero",
    ),
    (lambda: rigid.SE3.identity().apply(np.ones(2)), "points: expected shape"),
    (lambda: rigid.SE2(np.array([2.0, 0, 0, 0])), "unit_complex_xy: expected a unit-norm"),
    (lambda: rigid.SE2.exp(np.ones(4)), "tangent: expected shape"),
    (lambda: rigid.SE2.from_matrix(np.diag([1.0, -1, 1])), "matrix: expected proper rotations"),
    (lambda: rigid.SE2.identity().apply(np.ones(3)), "points: expected shape"),
    (lambda: rigid.SE2.from_rotation_and_translation(np.nan, np.zeros(2)), "theta: contains NaN"),
    (
        lambda: cameras.PerspectiveCamera(np.zeros((3, 3)), _EYE, np.zeros(3)),
        "K: expected nonsingular",
    ),
    (lambda: cameras.PerspectiveCamera(_K, -_EYE, np.zeros(3)), "R: expected proper"),
    (lambda: cameras.PerspectiveCamera(_K, _EYE, np.zeros(2)), r"t: expected shape \(\.\.\., 3\)"),
    (
        lambda: cameras.PerspectiveCamera(_K, np.stack([_EYE, _EYE]), np.zeros(3)),
        "t: expected equal leading",
    ),
    (
        lambda: cameras.PerspectiveCamera.from_projection_matrix(np.ones((3, 3))),
        r"P: expected shape \(\.\.\., 3, 4\)",
    ),
    (
        lambda: cameras.PerspectiveCamera.from_projection_matrix(np.ones((3, 4))),
        "P: expected a rank-3",
    ),
    (
        lambda: cameras.PerspectiveCamera.from_projection_matrix(np.full((3, 4), np.nan)),
        "P: contains NaN",
    ),
    (
        lambda: cameras.PerspectiveCamera(_K, _EYE, np.zeros(3)).project(np.ones((2, 2))),
        "points: expected shape",
    ),
    (
        lambda: cameras.PerspectiveCamera(_K, _EYE, np.zeros(3)).backproject(np.ones(3)),
        "pixels: expected shape",
    ),
    (lambda: cameras.OrthographicCamera(-1.0, _EYE, np.zeros(2)), "scale: expected positive"),
    (lambda: cameras.OrthographicCamera(1.0, _EYE[:2], np.zeros(2)), "R: expected shape"),
]


@pytest.mark.parametrize(("call", "match"), _BAD, ids=[m for _, m in _BAD])
def test_bad_input_raises_value_error_naming_the_argument(call, match):
    with pytest.raises(ValueError, match=match):
        call()
