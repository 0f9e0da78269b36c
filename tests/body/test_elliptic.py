"""Paper 001's elliptic-cylinder body: FK against scipy rotation products, surface geometry,
the ramp prior, and the mocap fit against known states and scipy's bounded least squares."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from jaxpose.body import elliptic
from jaxpose.body.elliptic import (
    DEFINED_JOINTS,
    DOF_LOWER,
    DOF_NAMES,
    DOF_UPPER,
    PARTS,
    EllipticBody,
    fit_to_joints,
    joint_positions,
    limit_penalty,
    part_transforms,
    sample_surface,
    surface_points,
)
from jaxpose.body.joints import JOINT_INDEX as J
from jaxpose.body.joints import LEFT_RIGHT_SWAP, joint_indices

D = {name: i for i, name in enumerate(DOF_NAMES)}
P = {name: i for i, name in enumerate(PARTS)}
DEFINED = list(joint_indices(DEFINED_JOINTS))
FRAMES = 12  # one compiled fit shape for every fit test


def _random_dof(rng, n, *, min_bend=0.3):
    """States inside the limits; hinges bent at least ``min_bend`` so twists are observable."""
    lo, hi = DOF_LOWER.copy(), DOF_UPPER.copy()
    lo[:3], hi[:3] = -1.0, 1.0
    lo[3:6], hi[3:6] = [-np.pi, -1.2, -np.pi], [np.pi, 1.2, np.pi]
    hinges = [D[k] for k in ("l_elbow_flexion", "r_elbow_flexion", "l_knee_flexion",
                             "r_knee_flexion")]  # fmt: skip
    lo[hinges] = min_bend
    # keep the long-axis rotation away from the Euler singularity at -90 degrees
    for name in ("l_shoulder_internal_rotation", "r_shoulder_internal_rotation"):
        lo[D[name]] = np.deg2rad(-80)
    return rng.uniform(lo, hi, (n, 22)).astype(np.float32)


def test_dof_layout_and_limits():
    assert len(DOF_NAMES) == 22 and DOF_NAMES[:6] == (
        "root_x", "root_y", "root_z", "trunk_yaw", "trunk_pitch", "trunk_roll")  # fmt: skip
    assert DOF_NAMES[6:10] == (
        "l_shoulder_flexion", "l_shoulder_internal_rotation", "l_shoulder_abduction",
        "l_elbow_flexion")  # fmt: skip
    assert sum(n.startswith(("l_", "r_")) for n in DOF_NAMES) == 16  # four per limb
    assert np.all(np.isinf(DOF_LOWER[:3])) and np.all(DOF_LOWER[3:] < DOF_UPPER[3:])
    np.testing.assert_allclose(np.rad2deg(DOF_UPPER[D["l_knee_flexion"]]), 135, rtol=1e-6)
    np.testing.assert_allclose(np.rad2deg(DOF_LOWER[D["r_hip_flexion"]]), -30, rtol=1e-6)
    assert len(DEFINED_JOINTS) == 17 and "l_hand" not in DEFINED_JOINTS


def test_rest_pose():
    body = EllipticBody()
    joints = np.asarray(joint_positions(body, np.zeros(22)))
    length, shoulder, hip = (np.asarray(x) for x in (body.length, body.shoulder, body.hip))
    np.testing.assert_allclose(joints[J["neck"]], [0, length[0], 0], atol=1e-6)
    np.testing.assert_allclose(joints[J["head_top"]], body.head_top, atol=1e-6)
    np.testing.assert_allclose(
        joints[J["r_wrist"]], shoulder * [-1, 1, 1] - [0, length[4] + length[5], 0], atol=1e-6
    )
    np.testing.assert_allclose(joints[J["l_ankle"]], hip - [0, length[6] + length[7], 0],
                               atol=1e-6)  # fmt: skip
    np.testing.assert_allclose(joints[J["l_hand"]], joints[J["l_wrist"]])  # not modelled
    R, t = part_transforms(body, np.zeros(22))
    np.testing.assert_allclose(R, np.broadcast_to(np.eye(3), (10, 3, 3)), atol=1e-7)
    np.testing.assert_allclose(t[P["l_lower_leg"]], joints[J["l_knee"]], atol=1e-6)


def test_fk_matches_scipy_rotation_products():
    rng = np.random.default_rng(0)
    body = EllipticBody()
    length, shoulder, hip = (np.asarray(x, float) for x in (body.length, body.shoulder, body.hip))
    dof = _random_dof(rng, 4, min_bend=0.0)
    R, t = (np.asarray(x, float) for x in part_transforms(body, dof))
    joints = np.asarray(joint_positions(body, dof), float)
    mirror = np.array([-1.0, 1, 1])
    for f in range(4):
        q = dof[f].astype(float)
        trunk = Rotation.from_euler("YXZ", q[3:6])
        # left arm: flexion about -x, internal rotation about -y, abduction about +z
        l_ua = trunk * Rotation.from_euler("XYZ", [-q[6], -q[7], q[8]])
        l_la = l_ua * Rotation.from_euler("X", -q[9])
        # right leg: mirrored ball joint, knee about +x
        r_ul = trunk * Rotation.from_euler("XYZ", [-q[18], q[19], -q[20]])
        r_ll = r_ul * Rotation.from_euler("X", q[21])
        for part, rot in (("trunk", trunk), ("l_upper_arm", l_ua), ("l_lower_arm", l_la),
                          ("r_upper_leg", r_ul), ("r_lower_leg", r_ll)):  # fmt: skip
            np.testing.assert_allclose(R[f, P[part]], rot.as_matrix(), atol=1e-5, err_msg=part)
        l_shoulder = q[:3] + trunk.apply(shoulder)
        l_elbow = l_shoulder + l_ua.apply([0, -length[2], 0])
        l_wrist = l_elbow + l_la.apply([0, -length[3], 0])
        r_hip = q[:3] + trunk.apply(hip * mirror)
        r_knee = r_hip + r_ul.apply([0, -length[8], 0])
        r_ankle = r_knee + r_ll.apply([0, -length[9], 0])
        expected = {"l_shoulder": l_shoulder, "l_elbow": l_elbow, "l_wrist": l_wrist,
                    "r_hip": r_hip, "r_knee": r_knee, "r_ankle": r_ankle,
                    "neck": q[:3] + trunk.apply([0, length[0], 0])}  # fmt: skip
        for name, want in expected.items():
            np.testing.assert_allclose(joints[f, J[name]], want, atol=2e-5, err_msg=name)


def test_anatomical_directions_and_mirror_symmetry():
    body = EllipticBody()

    def joints(**angles):
        q = np.zeros(22, np.float32)
        for name, value in angles.items():
            q[D[name]] = value
        return np.asarray(joint_positions(body, q))

    rest = joints()
    assert joints(l_shoulder_flexion=1.0)[J["l_elbow"], 2] > 0.1  # forward
    assert joints(r_shoulder_abduction=1.0)[J["r_elbow"], 0] < rest[J["r_elbow"], 0] - 0.1
    assert joints(l_hip_abduction=0.5)[J["l_knee"], 0] > rest[J["l_knee"], 0] + 0.1
    assert joints(r_knee_flexion=1.0)[J["r_ankle"], 2] < -0.1  # backward
    assert joints(trunk_pitch=0.5)[J["neck"], 2] > 0.1  # lean forward
    assert joints(trunk_yaw=np.pi / 2)[J["l_hip"], 2] < -0.05  # turned left: left hip back
    rng = np.random.default_rng(1)
    q = _random_dof(rng, 1)[0]
    q[:6] = 0.0
    swapped = q.copy()
    swapped[6:10], swapped[10:14] = q[10:14], q[6:10]
    swapped[14:18], swapped[18:22] = q[18:22], q[14:18]
    a, b = joint_positions(body, q), joint_positions(body, swapped)
    np.testing.assert_allclose(np.asarray(b)[list(LEFT_RIGHT_SWAP)] * [-1, 1, 1], a, atol=1e-6)


def test_limit_penalty_is_a_ramp_outside_the_limits():
    rng = np.random.default_rng(2)
    inside = _random_dof(rng, 8, min_bend=0.0)
    np.testing.assert_array_equal(limit_penalty(inside), 0.0)
    q = inside[0].copy()
    q[D["l_elbow_flexion"]] = -0.1
    q[D["r_knee_flexion"]] = DOF_UPPER[D["r_knee_flexion"]] + 0.2
    q[0] = 1e3  # translations are unlimited
    np.testing.assert_allclose(limit_penalty(q), 0.3, rtol=1e-5)
    grad = np.asarray(jax.grad(lambda x: limit_penalty(x))(jnp.asarray(q)))
    assert grad[D["l_elbow_flexion"]] == -1.0 and grad[D["r_knee_flexion"]] == 1.0
    assert np.count_nonzero(grad) == 2


def test_surface_points_lie_on_the_elliptic_cylinders():
    rng = np.random.default_rng(3)
    body = EllipticBody()
    dof = _random_dof(rng, 2, min_bend=0.0)
    coords = sample_surface(body, 5, 12)
    assert coords.part.shape == (10 * 5 * 12,)
    assert np.all((coords.u > 0) & (coords.u < 1)) and set(np.asarray(coords.part)) == set(
        range(10)
    )
    points, normals = surface_points(body, dof, *coords)
    assert points.shape == normals.shape == (2, 600, 3)
    R, t = (np.asarray(x, float) for x in part_transforms(body, dof))
    part = np.asarray(coords.part)
    local = np.einsum("fnji,fnj->fni", R[:, part], np.asarray(points) - t[:, part])
    a, b = np.asarray(body.semi_axes)[part].T
    np.testing.assert_allclose((local[..., 0] / a) ** 2 + (local[..., 2] / b) ** 2, 1.0,
                               atol=1e-4)  # fmt: skip
    axis = np.where(part < 2, 1.0, -1.0) * np.asarray(coords.u) * np.asarray(body.length)[part]
    np.testing.assert_allclose(local[..., 1], np.broadcast_to(axis, (2, 600)), atol=1e-5)
    # normals: unit, outward, orthogonal to both surface tangents (central differences)
    n = np.asarray(normals, float)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-5)
    eps = 1e-3
    u, theta = np.asarray(coords.u), np.asarray(coords.theta)
    for du, dt in ((eps, 0.0), (0.0, eps)):
        plus = surface_points(body, dof, part, u + du, theta + dt)[0]
        minus = surface_points(body, dof, part, u - du, theta - dt)[0]
        tangent = np.asarray(plus - minus, float) / (2 * eps)
        cos = np.sum(tangent * n, -1) / np.linalg.norm(tangent, axis=-1)
        assert np.max(np.abs(cos)) < 2e-3
    centre = t[:, part] + np.einsum("fnij,nj->fni", R[:, part],
                                    np.stack([0 * axis, axis, 0 * axis], -1))  # fmt: skip
    assert np.all(np.sum((np.asarray(points) - centre) * n, -1) > 0)


def test_batched_equals_loop_and_no_retrace(trace_counter):
    traces = trace_counter(elliptic, "_transforms")
    rng = np.random.default_rng(4)
    body = EllipticBody()
    dof = _random_dof(rng, 6)
    batched = joint_positions(body, dof)
    first = len(traces)
    again = joint_positions(body, dof[::-1].copy())
    assert len(traces) == first <= 1
    for k in range(6):
        np.testing.assert_allclose(batched[k], joint_positions(body, dof[k]), atol=1e-6)
    np.testing.assert_allclose(again[::-1], batched, atol=1e-6)
    mapped = jax.jit(jax.vmap(lambda d: joint_positions(body, d)))(dof)
    np.testing.assert_allclose(mapped, batched, atol=1e-6)


def _subject():
    """A body unlike the default: from_joints must read its sizes off the joints."""
    default = EllipticBody()
    length = np.asarray(default.length) * 1.08
    return EllipticBody(length=length, shoulder=[0.2, 0.45, 0.02], hip=[0.1, -0.06, 0.01],
                        spine=[0, 0.25, -0.03], head=[0, 0.63, 0.04],
                        head_top=[0, length[0] + length[1], 0])  # fmt: skip


def test_from_joints_recovers_the_sizes():
    rng = np.random.default_rng(5)
    true = _subject()
    joints = joint_positions(true, _random_dof(rng, 7))
    fit = EllipticBody.from_joints(joints)
    for name in ("length", "shoulder", "hip", "spine", "head", "head_top"):
        np.testing.assert_allclose(getattr(fit, name), getattr(true, name), atol=2e-5,
                                   err_msg=name)  # fmt: skip


@pytest.mark.slow
def test_fit_recovers_known_states():
    rng = np.random.default_rng(6)
    true = _subject()
    dof = _random_dof(rng, FRAMES)
    dof[:3, [D["l_elbow_flexion"], D["r_knee_flexion"]]] = 0.0  # straight limbs: twist free
    joints = joint_positions(true, dof)
    result = fit_to_joints(EllipticBody.from_joints(joints), joints)
    assert result.dof.shape == (FRAMES, 22) and result.rms.shape == (FRAMES,)
    assert np.all(result.dof >= DOF_LOWER) and np.all(result.dof <= DOF_UPPER)
    err = np.linalg.norm(np.asarray(joint_positions(true, result.dof) - joints), axis=-1)
    assert np.max(err[:, DEFINED]) < 1e-3 and np.max(result.rms) < 1e-3
    np.testing.assert_allclose(result.rms, np.sqrt(np.mean(err[:, DEFINED] ** 2, -1)),
                               atol=1e-5)  # fmt: skip
    # states agree where they are observable (every limb bent), trunk angles modulo 2 pi
    diff = np.asarray(result.dof) - dof
    diff[:, 3:6] = (diff[:, 3:6] + np.pi) % (2 * np.pi) - np.pi
    assert np.max(np.abs(diff[3:])) < 1e-3


def test_fit_matches_scipy_on_noisy_joints():
    """With noisy targets the fit is a genuine optimisation: compare with scipy's trf."""
    rng = np.random.default_rng(7)
    body = EllipticBody()
    dof = _random_dof(rng, FRAMES)
    joints = np.asarray(joint_positions(body, dof))
    joints = joints + rng.normal(scale=0.02, size=joints.shape).astype(np.float32)
    result = fit_to_joints(body, joints)
    single = jax.jit(lambda x, target: elliptic._residual(x, (body, target)))
    jac = jax.jit(jax.jacfwd(lambda x, target: elliptic._residual(x, (body, target))))
    starts = np.asarray(jnp.clip(elliptic._initial_dof(jnp.asarray(joints), None), DOF_LOWER,
                                 DOF_UPPER))  # fmt: skip
    for f in range(4):
        target = joints[f, DEFINED]
        ref = least_squares(lambda x, t=target: np.asarray(single(x.astype(np.float32), t), float),
                            starts[f].astype(float), bounds=(DOF_LOWER, DOF_UPPER),
                            jac=lambda x, t=target: np.asarray(jac(x.astype(np.float32), t), float),
                            method="trf", x_scale="jac")  # fmt: skip
        ours = 0.5 * float(np.sum(np.asarray(single(result.dof[f], target)) ** 2))
        assert ours <= ref.cost * (1 + 1e-3) + 1e-7, (f, ours, ref.cost)
    assert np.all(result.rms > 0.005) and np.all(result.rms < 0.05)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda b: joint_positions(b, np.zeros(21)), "dof"),
        (lambda b: part_transforms(b, np.full(22, np.nan)), "dof"),
        (lambda b: joint_positions("body", np.zeros(22)), "body"),
        (lambda b: surface_points(b, np.zeros(22), [10], [0.5], [0.0]), "part"),
        (lambda b: surface_points(b, np.zeros(22), [0], [1.5], [0.0]), "u"),
        (lambda b: surface_points(b, np.zeros(22), [0.0], [0.5], [0.0]), "part"),
        (lambda b: surface_points(b, np.zeros(22), [0, 1], [0.5], [0.0]), "u"),
        (lambda b: sample_surface(b, 0, 8), "n_len"),
        (lambda b: fit_to_joints(b, np.zeros((3, 17, 3))), "joints"),
        (lambda b: EllipticBody(length=-np.ones(10)), "length"),
        (lambda b: EllipticBody.from_joints(np.full((2, 21, 3), np.inf)), "joints"),
    ],
)
def test_bad_input_raises(call, match):
    with pytest.raises(ValueError, match=match):
        call(EllipticBody())


@pytest.mark.requires_data
def test_fit_on_a_real_clip():
    """Real CMU walking: the rigid trunk and the missing clavicles leave about 1 cm."""
    from jaxpose.body.mocap import load_clip
    from jaxpose.data import data_path

    joints = load_clip(data_path("cmu_mocap", "bvh_max", "131_01.bvh")).joints()
    joints = joints[::80][:FRAMES].astype(np.float32)
    result = fit_to_joints(EllipticBody.from_joints(joints), joints)
    rms = np.asarray(result.rms)
    assert np.all(result.dof >= DOF_LOWER) and np.all(result.dof <= DOF_UPPER)
    assert np.median(rms) < 0.02 and np.max(rms) < 0.06, rms
