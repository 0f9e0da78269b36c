"""Paper 002's tapered-cylinder skeleton: FK against scipy rotation products, Jacobians against
finite differences and the revolute formula, segment distances against brute force."""

import jax
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from jaxpose.body import tapered
from jaxpose.body.joints import JOINT_INDEX as J
from jaxpose.body.tapered import (
    ANGLE_LOWER,
    ANGLE_NAMES,
    ANGLE_UPPER,
    PARTS,
    PENETRATION_PAIRS,
    TaperedSkeleton,
    clip_to_limits,
    forward_kinematics,
    jacobian,
    segment_distance,
    self_penetration,
)
from jaxpose.core.rigid import SE3

A = {name: i for i, name in enumerate(ANGLE_NAMES)}
P = {name: i for i, name in enumerate(PARTS)}
IDENTITY = np.array([1.0, 0, 0, 0, 0, 0, 0], np.float32)


def _random_angles(rng, n=None):
    """Angles inside the limits (away from the long-axis gimbal at +-90 degrees)."""
    size = (len(ANGLE_NAMES),) if n is None else (n, len(ANGLE_NAMES))
    return rng.uniform(ANGLE_LOWER * 0.9, ANGLE_UPPER * 0.9, size).astype(np.float32)


def _random_root(rng):
    q = Rotation.random(random_state=rng).as_quat(scalar_first=True)
    return np.concatenate([q, rng.normal(size=3)]).astype(np.float32)


def _rot(axes_angles):
    """scipy product of rotations about signed unit axes, applied in order (intrinsic)."""
    out = Rotation.identity()
    for axis, angle in axes_angles:
        out = out * Rotation.from_rotvec(np.asarray(axis, float) * angle)
    return out


def test_rest_pose_has_the_stated_lengths():
    skel = TaperedSkeleton()
    pose = forward_kinematics(skel, IDENTITY, np.zeros(30))
    parts, shoulder, hip = (np.asarray(x) for x in (skel.parts, skel.shoulder, skel.hip))
    np.testing.assert_allclose(
        np.linalg.norm(pose.end - pose.start, axis=-1), parts[:, 0], rtol=1e-6
    )
    joints = np.asarray(pose.joints)
    np.testing.assert_allclose(joints[J["pelvis"]], 0.0)
    np.testing.assert_allclose(joints[J["head_top"]], [0, parts[:4, 0].sum(), 0], atol=1e-6)
    neck = parts[:2, 0].sum()
    np.testing.assert_allclose(
        joints[J["l_shoulder"]], np.array([0, neck, 0]) + shoulder, atol=1e-6
    )
    np.testing.assert_allclose(
        joints[J["r_hand"]],
        [-shoulder[0], neck + shoulder[1] - parts[7:10, 0].sum(), 0],
        atol=1e-6,
    )
    ankle = hip + np.array([0, -parts[10:12, 0].sum(), 0])
    np.testing.assert_allclose(joints[J["l_ankle"]], ankle, atol=1e-6)
    np.testing.assert_allclose(joints[J["l_toe"]], ankle + [0, 0, parts[12, 0]], atol=1e-6)
    np.testing.assert_allclose(pose.radii, parts[:, 1:])
    assert float(self_penetration(skel, IDENTITY, np.zeros(30))) == 0.0


def test_fk_matches_scipy_rotation_products():
    rng = np.random.default_rng(0)
    skel = TaperedSkeleton()
    parts = np.asarray(skel.parts, float)
    shoulder_offset, hip_offset = np.asarray(skel.shoulder), np.asarray(skel.hip)
    for _ in range(3):
        q, root = _random_angles(rng), _random_root(rng)
        joints = np.asarray(forward_kinematics(skel, SE3(root), q).joints, float)
        r_root = Rotation.from_quat(root[:4], scalar_first=True)
        pelvis = root[4:].astype(float)
        spine = pelvis + r_root.apply([0, parts[0, 0], 0])
        # spine revolutes about +x, +y, -z (flexion, rotation, lateral flexion to the left)
        r_th = r_root * Rotation.from_euler("XYZ", [q[0], q[1], -q[2]])
        neck = spine + r_th.apply([0, parts[1, 0], 0])
        r_neck = r_th * Rotation.from_euler("XYZ", [q[3], q[4], -q[5]])
        head = neck + r_neck.apply([0, parts[2, 0], 0])
        head_top = head + r_neck.apply([0, parts[3, 0], 0])
        # left arm: shoulder about -x, -y, +z; elbow about -x; wrist about -z then -x
        shoulder = neck + r_th.apply(shoulder_offset)
        i = A["l_shoulder_flexion"]
        r_ua = r_th * Rotation.from_euler("XYZ", [-q[i], -q[i + 1], q[i + 2]])
        elbow = shoulder + r_ua.apply([0, -parts[4, 0], 0])
        r_fa = r_ua * Rotation.from_euler("X", -q[A["l_elbow_flexion"]])
        wrist = elbow + r_fa.apply([0, -parts[5, 0], 0])
        r_hand = r_fa * Rotation.from_euler(
            "ZX", [-q[A["l_wrist_flexion"]], -q[A["l_wrist_radial_deviation"]]]
        )
        hand = wrist + r_hand.apply([0, -parts[6, 0], 0])
        # right leg: hip about -x, +y, -z (mirrored); knee about +x; ankle about -x then +z
        hip = pelvis + r_root.apply(hip_offset * np.array([-1, 1, 1]))
        i = A["r_hip_flexion"]
        r_th_leg = r_root * Rotation.from_euler("XYZ", [-q[i], q[i + 1], -q[i + 2]])
        knee = hip + r_th_leg.apply([0, -parts[13, 0], 0])
        r_shin = r_th_leg * Rotation.from_euler("X", q[A["r_knee_flexion"]])
        ankle = knee + r_shin.apply([0, -parts[14, 0], 0])
        r_foot = r_shin * Rotation.from_euler(
            "XZ", [-q[A["r_ankle_dorsiflexion"]], q[A["r_foot_inversion"]]]
        )
        toe = ankle + r_foot.apply([0, 0, parts[15, 0]])
        expected = {
            "spine": spine, "neck": neck, "head": head, "head_top": head_top,
            "l_shoulder": shoulder, "l_elbow": elbow, "l_wrist": wrist, "l_hand": hand,
            "r_hip": hip, "r_knee": knee, "r_ankle": ankle, "r_toe": toe,
        }  # fmt: skip
        for name, want in expected.items():
            np.testing.assert_allclose(joints[J[name]], want, atol=2e-5, err_msg=name)


def test_anatomical_directions_and_mirror_symmetry():
    skel = TaperedSkeleton()

    def joints(**angles):
        q = np.zeros(30, np.float32)
        for name, value in angles.items():
            q[A[name]] = value
        return np.asarray(forward_kinematics(skel, IDENTITY, q).joints)

    rest = joints()
    # positive = the named motion: forward (+z), away from the midline, left (+x) ...
    assert joints(l_shoulder_flexion=1.0)[J["l_elbow"], 2] > 0.1
    assert joints(l_shoulder_abduction=1.0)[J["l_elbow"], 0] > rest[J["l_elbow"], 0] + 0.1
    assert joints(r_shoulder_abduction=1.0)[J["r_elbow"], 0] < rest[J["r_elbow"], 0] - 0.1
    assert joints(l_knee_flexion=1.0)[J["l_ankle"], 2] < -0.1
    assert joints(l_ankle_dorsiflexion=0.3)[J["l_toe"], 1] > rest[J["l_toe"], 1] + 0.01
    assert joints(spine_flexion=0.5)[J["neck"], 2] > 0.05
    assert joints(spine_lateral_flexion=0.5)[J["neck"], 0] > 0.05
    bent = {"l_elbow_flexion": 1.5, "r_elbow_flexion": 1.5}
    inward = joints(l_shoulder_internal_rotation=0.5, **bent)[J["l_wrist"], 0]
    assert inward < joints(**bent)[J["l_wrist"], 0] - 0.05
    # the right side mirrors the left: equal angles give mirror-image limbs
    rng = np.random.default_rng(1)
    q = _random_angles(rng)
    q[:6] = 0.0
    swapped = q.copy()
    n = len(ANGLE_NAMES)
    for i in range(n):
        if ANGLE_NAMES[i].startswith("l_"):
            k = A["r_" + ANGLE_NAMES[i][2:]]
            swapped[i], swapped[k] = q[k], q[i]
    a = np.asarray(forward_kinematics(skel, IDENTITY, q).joints)
    b = np.asarray(forward_kinematics(skel, IDENTITY, swapped).joints)
    from jaxpose.body.joints import LEFT_RIGHT_SWAP

    np.testing.assert_allclose(b[list(LEFT_RIGHT_SWAP)] * [-1, 1, 1], a, atol=1e-6)


def test_clip_to_limits():
    rng = np.random.default_rng(2)
    q = rng.uniform(-4, 4, (50, 30)).astype(np.float32)
    clipped = np.asarray(clip_to_limits(q))
    assert np.all(clipped >= ANGLE_LOWER) and np.all(clipped <= ANGLE_UPPER)
    inside = (q >= ANGLE_LOWER) & (q <= ANGLE_UPPER)
    np.testing.assert_array_equal(clipped[inside], q[inside])
    np.testing.assert_array_equal(
        clipped[q < ANGLE_LOWER], np.broadcast_to(ANGLE_LOWER, q.shape)[q < ANGLE_LOWER]
    )
    # the limits are the AAOS ranges: e.g. knee 0..135 degrees, elbow 0..150
    np.testing.assert_allclose(np.rad2deg(ANGLE_UPPER[A["l_knee_flexion"]]), 135, rtol=1e-6)
    np.testing.assert_allclose(np.rad2deg(ANGLE_LOWER[A["r_elbow_flexion"]]), 0)


def test_jacobian_matches_central_differences():
    rng = np.random.default_rng(3)
    skel, root = TaperedSkeleton(), _random_root(rng)
    q = _random_angles(rng)
    jac = np.asarray(jacobian(skel, root, q))
    assert jac.shape == (21, 3, 30)
    eps = 1e-3
    fd = np.empty_like(jac)
    for k in range(30):
        dq = np.zeros(30, np.float32)
        dq[k] = eps
        plus = np.asarray(forward_kinematics(skel, root, q + dq).joints, float)
        minus = np.asarray(forward_kinematics(skel, root, q - dq).joints, float)
        fd[..., k] = (plus - minus) / (2 * eps)
    np.testing.assert_allclose(jac, fd, atol=5e-4)


def test_jacobian_matches_revolute_columns_on_the_arm_chain():
    """Column k of d p / d q is omega_k x (p - p_joint) for a revolute up the chain, else 0."""
    rng = np.random.default_rng(4)
    skel, root = TaperedSkeleton(), _random_root(rng)
    q = _random_angles(rng)
    joints = np.asarray(forward_kinematics(skel, root, q).joints, float)
    jac = np.asarray(jacobian(skel, root, q), float)
    r_root = Rotation.from_quat(root[:4], scalar_first=True)
    chain = [  # (joint the revolutes sit at, their angle names), shoulder down to wrist
        ("spine", ["spine_flexion", "spine_rotation", "spine_lateral_flexion"]),
        ("l_shoulder", ["l_shoulder_flexion", "l_shoulder_internal_rotation",
                        "l_shoulder_abduction"]),
        ("l_elbow", ["l_elbow_flexion"]),
        ("l_wrist", ["l_wrist_flexion", "l_wrist_radial_deviation"]),
    ]  # fmt: skip
    frame = r_root
    tip = joints[J["l_hand"]]
    expected = np.zeros((3, 30))
    for joint, names in chain:
        for name in names:
            axis = np.asarray(tapered.TREE.dofs[A[name]].axis, float)
            omega = frame.apply(axis)  # world axis of this revolute (after those before it)
            expected[:, A[name]] = np.cross(omega, tip - joints[J[joint]])
            frame = frame * Rotation.from_rotvec(axis * q[A[name]])
    np.testing.assert_allclose(jac[J["l_hand"]], expected, atol=2e-5)
    # joints upstream of a revolute do not move with it
    assert np.all(jac[J["l_shoulder"], :, A["l_elbow_flexion"]] == 0)
    assert np.all(jac[J["r_hand"], :, A["l_shoulder_flexion"]] == 0)


def test_segment_distance_matches_dense_sampling():
    rng = np.random.default_rng(5)
    n = 24
    p0, p1, q0, q1 = (rng.normal(size=(n, 3)) for _ in range(4))
    p1[0] = p0[0] + (q1[0] - q0[0])  # parallel
    normal = np.cross(p1[1] - p0[1], rng.normal(size=3))
    normal /= np.linalg.norm(normal)
    q0[1], q1[1] = p0[1] + normal, p1[1] + normal  # parallel, overlapping, 1 apart
    q0[2] = 0.5 * (p0[2] + p1[2])  # touching
    p1[3] = p0[3] - 3 * (q1[3] - q0[3])  # antiparallel
    out = segment_distance(p0, p1, q0, q1)
    grid = np.linspace(0, 1, 801)
    for k in range(n):
        a = p0[k] + grid[:, None] * (p1[k] - p0[k])
        b = q0[k] + grid[:, None] * (q1[k] - q0[k])
        brute = np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)).min()
        d = float(out.distance[k])
        assert d <= brute + 1e-5, k
        assert brute - d <= 2e-3 * (1 + np.abs(p1[k] - p0[k]).sum()), k
        # the returned parameters realise the distance
        gap = p0[k] + out.s[k] * (p1[k] - p0[k]) - q0[k] - out.t[k] * (q1[k] - q0[k])
        np.testing.assert_allclose(np.linalg.norm(gap), d, atol=1e-5)
    np.testing.assert_allclose(out.distance[1], 1.0, rtol=1e-5)
    assert float(out.distance[2]) < 1e-5


def test_self_penetration_sums_over_nonadjacent_pairs():
    skel = TaperedSkeleton()
    assert len(PENETRATION_PAIRS) == len(PARTS) * (len(PARTS) - 1) // 2 - (len(PARTS) - 1)
    parents = tapered.TREE.parents
    assert all(parents[j] != i and parents[i] != j for i, j in PENETRATION_PAIRS)
    # left hand on the chest: shoulder adducted and internally rotated, elbow bent
    q = np.zeros(30, np.float32)
    q[A["l_shoulder_flexion"]], q[A["l_shoulder_abduction"]] = 0.5, -0.5
    q[A["l_elbow_flexion"]], q[A["l_shoulder_internal_rotation"]] = 2.5, 1.2
    pose = forward_kinematics(skel, IDENTITY, q)
    total = float(self_penetration(skel, IDENTITY, q))
    start, end, radii = (np.asarray(x, float) for x in (pose.start, pose.end, pose.radii))
    expected, hits = 0.0, set()
    for i, j in PENETRATION_PAIRS:
        c = segment_distance(start[i], end[i], start[j], end[j])
        r_i = radii[i, 0] + float(c.s) * (radii[i, 1] - radii[i, 0])
        r_j = radii[j, 0] + float(c.t) * (radii[j, 1] - radii[j, 0])
        depth = r_i + r_j - float(c.distance)
        if depth > 0:
            expected += depth
            hits.add((PARTS[i], PARTS[j]))
    assert total > 0.01
    np.testing.assert_allclose(total, expected, rtol=1e-4)
    assert any("l_forearm" in h or "l_hand" in h for h in hits)
    grad = jax.grad(lambda x: tapered._penetration_jit(skel, IDENTITY, x))(q)
    assert np.all(np.isfinite(grad)) and np.any(grad != 0)


def test_vmap_equals_loop_and_no_retrace(trace_counter):
    traces = trace_counter(tapered, "_fk")
    rng = np.random.default_rng(6)
    skel = TaperedSkeleton()
    roots = np.stack([_random_root(rng) for _ in range(5)])
    q = _random_angles(rng, 5)
    batched = forward_kinematics(skel, roots, q)
    first = len(traces)
    again = forward_kinematics(skel, roots[::-1].copy(), q[::-1].copy())
    assert len(traces) == first <= 1
    for k in range(5):
        single = forward_kinematics(skel, roots[k], q[k])
        np.testing.assert_allclose(batched.joints[k], single.joints, atol=1e-6)
        np.testing.assert_allclose(again.joints[4 - k], single.joints, atol=1e-6)
    mapped = jax.jit(jax.vmap(lambda r, a: forward_kinematics(skel, r, a).joints))(roots, q)
    np.testing.assert_allclose(mapped, batched.joints, atol=1e-6)
    # one root pose broadcast over many angle vectors
    shared = forward_kinematics(skel, roots[0], q)
    np.testing.assert_allclose(shared.joints[0], batched.joints[0], atol=1e-6)


def test_from_joints_recovers_the_skeleton():
    rng = np.random.default_rng(7)
    true = TaperedSkeleton(
        parts=np.asarray(TaperedSkeleton().parts) * [1.1, 1.0, 1.0],
        shoulder=[0.2, -0.05, 0.01],
        hip=[0.1, -0.077, 0.02],  # 1.1 times the default height, like the lengths
    )
    roots = np.stack([_random_root(rng) for _ in range(5)])
    joints = forward_kinematics(true, roots, _random_angles(rng, 5)).joints
    fit = TaperedSkeleton.from_joints(joints)
    np.testing.assert_allclose(fit.parts[:, 0], true.parts[:, 0], atol=1e-5)
    np.testing.assert_allclose(fit.shoulder, true.shoulder, atol=1e-5)
    np.testing.assert_allclose(fit.hip, true.hip, atol=1e-5)
    np.testing.assert_allclose(fit.parts[:, 1:] / true.parts[:, 1:], 1.1, rtol=1e-3)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda s: forward_kinematics(s, IDENTITY, np.zeros(29)), "angles"),
        (lambda s: forward_kinematics(s, IDENTITY * 2, np.zeros(30)), "root_pose"),
        (lambda s: forward_kinematics(s, IDENTITY[:6], np.zeros(30)), "root_pose"),
        (
            lambda s: forward_kinematics(s, np.tile(IDENTITY, (3, 1)), np.zeros((2, 30))),
            "broadcast",
        ),
        (lambda s: jacobian(s, IDENTITY, np.full(30, np.nan)), "angles"),
        (lambda s: forward_kinematics("skel", IDENTITY, np.zeros(30)), "skel"),
        (lambda s: clip_to_limits(np.zeros((2, 3))), "angles"),
        (lambda s: segment_distance(np.zeros(3), np.zeros(3), np.zeros(3), np.ones(3)), "p1"),
        (lambda s: TaperedSkeleton(parts=-np.asarray(s.parts)), "parts"),
        (lambda s: TaperedSkeleton.from_joints(np.zeros((4, 20, 3))), "joints"),
    ],
)
def test_bad_input_raises(call, match):
    with pytest.raises(ValueError, match=match):
        call(TaperedSkeleton())
