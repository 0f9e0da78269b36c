"""Parallax-aware registration of multi-level sub-parts (jaxpose.assembly.parallax)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import ndimage

from jaxpose.assembly import hypothesis_scores as hs
from jaxpose.assembly import parallax as px
from jaxpose.assembly import registration as reg
from jaxpose.assembly import residuals as res
from jaxpose.assembly.blocks import LIBRARY, block_index
from jaxpose.assembly.boxes import boxes_from_layout, footprint_centroid_px
from jaxpose.assembly.lattice import BlockPlacement
from jaxpose.assembly.rig import RIG_INTRINSICS
from jaxpose.assembly.state import AssemblyState, layout
from jaxpose.core.lsq import multistart_least_squares
from jaxpose.synth import block_scene as scene

P = BlockPlacement.on_lattice
PRINCIPAL = np.array([RIG_INTRINSICS.cx, RIG_INTRINSICS.cy])


def cross_stack(top=(0, 0, 3, 1)) -> AssemblyState:
    """Four 2x4 bricks stacked crosswise (the test world's "cross_stack"), the top one at
    lattice pose ``top``."""
    part = {
        block_index("red_2x4"): P(0, 0, 0, 0),
        block_index("blue_2x4"): P(0, 0, 1, 1),
        block_index("green_2x4"): P(0, 0, 2, 0),
        block_index("yellow_2x4"): P(*top),
    }
    return AssemblyState.from_layout([part], LIBRARY)


def boxes_of(state):
    return [boxes_from_layout(p) for p in layout(state)]


@pytest.mark.parametrize("modality", ["rgb", "depth"])
def test_layers_composite_to_the_canonical_template(modality):
    boxes = boxes_of(cross_stack())[0]
    assert np.allclose(px.layer_heights(boxes), [76.8, 57.6, 38.4, 19.2], atol=1e-4)
    size = res.grid_size_px(boxes)
    flat = np.asarray(res.render_parts([boxes], size, modality)[0])
    layers = px.render_layers([boxes], size, modality, num_layers=6)
    assert layers.layers.shape == (1, 6, size, size, flat.shape[-1] + 1)
    sampled = layers.layers[0].reshape(6, -1, flat.shape[-1] + 1)
    np.testing.assert_allclose(px._composite(sampled).reshape(flat.shape), flat, atol=1e-4)
    k = np.asarray(layers.factors[0])
    # the reference height lies between the lowest and the highest layer; padding is zero
    assert k[0] > 0 > k[3] and np.all(np.diff(k[:4]) < 0) and np.all(k[4:] == 0)
    np.testing.assert_allclose(layers.origin[0], footprint_centroid_px(boxes), atol=1e-5)


@pytest.mark.slow
def test_no_shift_on_the_axis_or_for_one_level():
    """With ``tau - R o`` at the principal point, or for a one-level sub-part anywhere, the
    layered residual is eq. 7's rigid residual of the canonical template."""
    rng = np.random.default_rng(0)
    image = jnp.asarray(rng.uniform(size=(120, 160, 3)), jnp.float32)
    present = jnp.asarray(rng.uniform(size=(120, 160)) > 0.1, jnp.float32)
    pose = jnp.array([0.4, 80.3, 60.7])
    tower = boxes_of(cross_stack())[0]
    flat_part = boxes_from_layout({0: BlockPlacement(0.0, 0.0, 0.0, 0)})
    for boxes, principal in ((tower, None), (flat_part, np.array([10.0, 100.0]))):
        size = res.grid_size_px(boxes)
        template = res.render_parts([boxes], size, "rgb")[0].reshape(-1, 3)
        layers = px.render_layers([boxes], size, "rgb")
        rot = np.array([[np.cos(0.4), -np.sin(0.4)], [np.sin(0.4), np.cos(0.4)]])
        if principal is None:  # tau - c - R o = 0
            principal = np.asarray(pose[1:]) - rot @ np.asarray(layers.origin[0])
        offsets = res.template_offsets(size)
        args = (image, present, layers.layers[0], layers.factors[0], layers.origin[0],
                jnp.asarray(principal, jnp.float32), offsets)  # fmt: skip
        ours = res.layered_residuals(pose, args)
        plain = res.warp_residuals(pose, (image, present, template, offsets))
        np.testing.assert_allclose(ours, plain, atol=1e-4)


@pytest.mark.slow
def test_residual_gradient_matches_finite_differences():
    """Gradients through the layer shifts and the composite (the Jacobian the solver uses):
    smooth layers and image, so central differences are accurate in float32, to 1% in the
    translations; in theta a 1e-3 rad step moves the outer samples across pixel boundaries
    (the kinks of bilinear interpolation), which costs central differences a few percent."""
    size = 32
    rows, cols = np.mgrid[0:size, 0:size]
    blobs = []
    for cx, cy, value in ((14.0, 15.0, 3.0), (18.0, 13.0, 2.0), (12.0, 19.0, 1.0)):
        alpha = 0.9 * np.exp(-((cols - cx) ** 2 + (rows - cy) ** 2) / 30.0)
        blobs.append(np.stack([value * alpha, alpha], -1))
    layers = jnp.asarray(np.stack(blobs), jnp.float32)
    image = ndimage.gaussian_filter(np.random.default_rng(1).normal(size=(90, 120)), 4.0)
    args = (jnp.asarray(50 * image[..., None], jnp.float32), jnp.ones((90, 120), jnp.float32),
            layers, jnp.array([0.06, -0.02, -0.09]), jnp.array([3.0, -2.0]),
            jnp.array([20.0, 15.0]), res.template_offsets(size))  # fmt: skip

    def sse(pose):
        return jnp.sum(res.layered_residuals(pose, args) ** 2)

    pose = jnp.array([0.7, 70.3, 45.6])
    grad = np.asarray(jax.grad(sse)(pose))
    for i, (step, rel) in enumerate(((1e-3, 0.05), (0.02, 1e-2), (0.02, 1e-2))):
        e = np.zeros(3, np.float32)
        e[i] = step
        numeric = (float(sse(pose + e)) - float(sse(pose - e))) / (2 * step)
        assert grad[i] == pytest.approx(numeric, rel=rel), i


def _frame(state, pose):
    """The test world's mesh render of ``state`` at ``pose`` (true perspective), pre-processed
    ideally: blocks by their labels, colour in [0, 1], height above the table in mm."""
    frame = scene.render_state(state, [pose])
    blocks = frame.labels >= 0
    rgb = np.where(blocks[..., None], frame.rgb / 255.0, 0.0).astype(np.float32)
    height = np.where(blocks, 606.0 - np.nan_to_num(frame.depth_mm), 0.0).astype(np.float32)
    ys, xs = np.nonzero(blocks)
    return rgb, height, np.zeros(blocks.shape, bool), np.array([[xs.mean(), ys.mean()]])


@pytest.mark.slow
def test_parallax_keeps_a_tall_tower_off_axis_from_losing_to_a_shifted_top():
    """A four-level tower far from the optical axis: eq. 7's single rigid motion explains the
    depth frame better with the top brick one stud off (the Table 1 failure); moving each
    layer by its parallax ranks the true state first in both modalities."""
    true = cross_stack()
    hypotheses = [boxes_of(s) for s in (true, cross_stack((1, 0, 3, 1)), cross_stack((0, 1, 3, 1)))]
    rgb, height, missing, centroids = _frame(true, scene.TablePose(150.0, -120.0, 2.0))
    common = {"rgb": rgb, "depth": height, "num_rotations": 8}
    plain = hs.score_hypotheses(hypotheses, centroids, missing, modality="depth", **common)
    assert np.max(plain.log_lik[1:] - plain.log_lik[0]) > 100.0  # a variant wins without it
    for modality in ("rgb", "depth"):
        ours = hs.score_hypotheses(
            hypotheses, centroids, missing, modality=modality, principal_point=PRINCIPAL, **common
        )
        assert np.all(ours.log_lik[1:] < ours.log_lik[0]), modality


@pytest.mark.slow
@pytest.mark.parametrize("modality", ["rgb", "depth"])
def test_composite_passes_reach_the_layered_models_minimum(modality):
    """register(parallax=...) solves eq. 7 with the layers composited at the pass's first pose
    (reg.PARALLAX_PASSES passes): its pose is a minimum of the exact layered residual, which
    a Levenberg-Marquardt run on that residual from there barely improves or moves."""
    boxes = boxes_of(cross_stack())[0]
    rgb, height, missing, centroids = _frame(cross_stack(), scene.TablePose(150.0, -120.0, 2.0))
    image = rgb if modality == "rgb" else height
    size = res.grid_size_px(boxes, hs._reach_px(boxes, centroids, PRINCIPAL))
    layers = px.render_layers([boxes], size, modality)
    templates = res.render_parts([boxes], res.grid_size_px(boxes), modality)
    result = reg.register(image, missing, templates, centroids, num_rotations=8,
                          parallax=layers, principal_point=PRINCIPAL)  # fmt: skip
    pose, sse = np.asarray(result.pose[0, 0]), float(result.sse[0, 0])
    image3 = jnp.asarray(image if image.ndim == 3 else image[..., None])
    args = (image3, jnp.asarray(~missing, jnp.float32), *(a[0] for a in layers),
            jnp.asarray(PRINCIPAL, jnp.float32), res.template_offsets(size))  # fmt: skip
    exact = multistart_least_squares(res.layered_residuals, pose[None], args,
                                     **reg.COARSE_TO_FINE_OPTIONS)  # fmt: skip
    assert sse == pytest.approx(float(jnp.sum(res.layered_residuals(pose, args) ** 2)), rel=1e-5)
    assert 2 * float(exact.best_cost) > 0.995 * sse
    moved = np.asarray(exact.best_value) - pose
    assert abs(moved[0]) < 0.01 and np.linalg.norm(moved[1:]) < 0.3, moved


def test_bad_parallax_input():
    boxes = boxes_of(cross_stack())[0]
    size = res.grid_size_px(boxes)
    templates = res.render_parts([boxes], size, "rgb")
    layers = px.render_layers([boxes], size, "rgb")
    image, missing = np.zeros((60, 80, 3), np.float32), np.zeros((60, 80), bool)
    centroid = np.array([[40.0, 30.0]])
    with pytest.raises(ValueError, match="parallax, principal_point"):
        reg.register(image, missing, templates, centroid, parallax=layers)
    with pytest.raises(ValueError, match="parallax.layers"):
        reg.register(image, missing, templates, centroid, principal_point=PRINCIPAL,
                     parallax=layers._replace(layers=layers.layers[..., :3]))  # fmt: skip
    with pytest.raises(ValueError, match="parallax"):
        reg.register(image, missing, templates, centroid, principal_point=PRINCIPAL,
                     parallax=tuple(layers))  # fmt: skip
    with pytest.raises(ValueError, match="principal_point"):
        reg.register(image, missing, templates, centroid, parallax=layers,
                     principal_point=np.zeros(3))  # fmt: skip
    with pytest.raises(ValueError, match="num_layers"):
        px.render_layers([boxes], size, "rgb", num_layers=2)
    with pytest.raises(ValueError, match="boxes"):
        px.layer_heights("tower")
