"""Registration of paper 003 eq. 7 and the scores of eq. 2, against scipy and known poses."""

import itertools

import numpy as np
import pytest
from helpers import warp_residuals_reference
from scipy.optimize import least_squares, linear_sum_assignment

from jaxpose.assembly import hypothesis_scores as hs
from jaxpose.assembly import placement
from jaxpose.assembly import registration as reg
from jaxpose.assembly import residuals as res
from jaxpose.assembly.boxes import boxes_from_layout
from jaxpose.assembly.lattice import BlockPlacement
from jaxpose.synth.top_faces import draw_top_faces

P = BlockPlacement
SHAPE = (72, 96)
PART = {4: P(0.0, 0.0, 0.0, 0), 2: P(16.0, 0.0, 19.2, 0)}  # blue 2x2 on a red 2x4
OTHER = {4: P(0.0, 0.0, 0.0, 0), 1: P(16.0, 0.0, 19.2, 0)}  # the same shape, a green 2x2
TRUE_POSE = np.array([2.3, 47.4, 35.8])  # > 90 degrees
# Eight rotation starts (not the paper's 25, which the benchmark uses): the count is not what these
# tests check, and with one count they share their compiled programs.
R = 8


def _frame(pose=TRUE_POSE, seed=0, occluder=False):
    rgb, depth = np.zeros((*SHAPE, 3)), np.zeros(SHAPE)
    boxes = boxes_from_layout(PART)
    draw_top_faces(rgb, depth, boxes, pose)
    ys, xs = np.nonzero(rgb.sum(-1) > 0)
    missing = np.zeros(SHAPE, bool)
    if occluder:
        missing[28:44, 36:46] = True
        rgb[missing] = (0.87, 0.68, 0.55)
        depth[missing] = 60.0
    rng = np.random.default_rng(seed)
    rgb += 0.05 * rng.standard_normal(rgb.shape)
    centroid = np.array([[xs.mean() + 3.0, ys.mean() - 2.0]])
    return rgb, depth, missing, centroid


@pytest.fixture(scope="module")
def templates():
    boxes = boxes_from_layout(PART)
    size = res.template_size_px([boxes])
    return size, res.render_parts([boxes], size, "rgb")


def _angle_error_deg(a, b):
    return abs(np.degrees((a - b + np.pi) % (2 * np.pi) - np.pi))


def test_recovers_a_known_planar_pose(templates):
    _, t = templates
    rgb, _, missing, centroid = _frame()
    result = reg.register(rgb, missing, t, centroid, num_rotations=R)
    pose = np.asarray(result.pose[0, 0])
    assert _angle_error_deg(pose[0], TRUE_POSE[0]) < 1.0
    assert np.linalg.norm(pose[1:] - TRUE_POSE[1:]) < 0.5


@pytest.mark.slow
def test_coarse_level_maps_the_pose_and_both_searches_agree(templates):
    """The coarse level's block means put the template's optimum at x_c = (x - 1/2) / 2: its
    residual is smallest at the mapped true pose; with and without the coarse level the
    registration recovers the same pose (the coarse run refines min(R, REFINE_STARTS) starts)."""
    _, t = templates
    rgb, _, missing, centroid = _frame()
    present = (~missing).astype(np.float32)
    image, weight, coarse, offsets = reg._coarse_level(
        np.asarray(rgb, np.float32), present, np.asarray(t, np.float32).reshape(1, -1, 3)
    )
    mapped = np.array([TRUE_POSE[0], *(TRUE_POSE[1:] - 0.5) / 2])

    def sse(pose):
        args = (image, weight, coarse[0], offsets)
        return float(
            np.sum(np.asarray(res.warp_residuals(np.asarray(pose, np.float32), args)) ** 2)
        )

    for delta in ([0.05, 0, 0], [0, 0.5, 0], [0, 0, -0.5], [-0.05, -0.5, 0.5]):
        assert sse(mapped) < sse(mapped + np.array(delta))
    fine = reg.register(rgb, missing, t, centroid, num_rotations=R, coarse_to_fine=False)
    both = reg.register(rgb, missing, t, centroid, num_rotations=R)
    assert fine.num_steps.shape == (1, 1, R) and both.num_steps.shape == (1, 1, reg.REFINE_STARTS)
    assert np.all(np.asarray(both.coarse_steps) > 0) and not np.any(np.asarray(fine.coarse_steps))
    np.testing.assert_allclose(both.pose[0, 0], fine.pose[0, 0], atol=0.05)
    assert float(both.sse[0, 0]) == pytest.approx(float(fine.sse[0, 0]), rel=1e-3)


def test_masked_occluder_does_not_move_the_optimum(templates):
    _, t = templates
    clean = reg.register(*_frame()[::2], t, _frame()[3], num_rotations=R)
    rgb, _, missing, centroid = _frame(occluder=True)
    masked = reg.register(rgb, missing, t, centroid, num_rotations=R)
    np.testing.assert_allclose(masked.pose[0, 0], clean.pose[0, 0], atol=0.15)
    assert float(masked.sse[0, 0]) < float(clean.sse[0, 0])  # hand pixels left out
    unmasked = reg.register(rgb, np.zeros(SHAPE, bool), t, centroid, num_rotations=R)
    assert float(unmasked.sse[0, 0]) > float(masked.sse[0, 0]) + 10.0


def test_best_cost_is_no_worse_than_scipy_trf_from_the_same_starts(templates):
    size, t = templates
    rgb, _, missing, centroid = _frame(seed=3)
    ours = reg.register(rgb, missing, t, centroid, num_rotations=R)
    present = (~missing).astype(np.float64)
    offsets = np.asarray(res.template_offsets(size), np.float64)
    flat = np.asarray(t[0], np.float64).reshape(-1, 3)
    starts = np.asarray(reg.registration_starts(centroid, R), np.float64)[0]
    args = (rgb, present, flat, offsets)
    residuals = warp_residuals_reference  # independent numpy eq. 7 (tests/helpers.py)
    scipy_best = min(least_squares(residuals, s, method="trf", args=args).cost for s in starts)
    ours_cost = 0.5 * np.sum(residuals(np.asarray(ours.pose[0, 0], np.float64), *args) ** 2)
    assert ours_cost <= scipy_best * 1.001


@pytest.mark.parametrize("coarse_to_fine", [True, False])
def test_problems_on_threads_equal_one_call(templates, coarse_to_fine):
    """Two templates x two segments: one problem per call on 2 or 3 threads gives, field by
    field and bit for bit, the single call that solves them one after the other."""
    _, t = templates
    rgb, _, missing, centroid = _frame()
    both = np.concatenate([np.asarray(t), res.render_parts([boxes_from_layout(OTHER)],
                                                           t.shape[1], "rgb")])  # fmt: skip
    centroids = np.concatenate([centroid, centroid + [[9.0, -4.0]]])
    kwargs = dict(num_rotations=R, coarse_to_fine=coarse_to_fine)
    one = reg.register(rgb, missing, both, centroids, threads=1, **kwargs)
    for threads in (2, 3):
        split = reg.register(rgb, missing, both, centroids, threads=threads, **kwargs)
        for name, a, b in zip(one._fields, one, split, strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=name)
    assert one.pose.shape == (2, 2, 3)


@pytest.mark.parametrize("threads", [1, 2])
def test_chosen_pairs_equal_their_entries_of_every_pair(templates, threads):
    """``pairs`` solves only the chosen (template, centroid) problems: bit for bit their entries
    of the all-pairs registration; the others NaN with no steps."""
    _, t = templates
    rgb, _, missing, centroid = _frame()
    both = np.concatenate([np.asarray(t), res.render_parts([boxes_from_layout(OTHER)],
                                                           t.shape[1], "rgb")])  # fmt: skip
    centroids = np.concatenate([centroid, centroid + [[9.0, -4.0]], [[20.0, 60.0]]])
    every = reg.register(rgb, missing, both, centroids, num_rotations=R, threads=threads)
    chosen = np.array([[True, False, True], [False, True, False]])
    some = reg.register(rgb, missing, both, centroids, num_rotations=R, threads=threads,
                        pairs=chosen)  # fmt: skip
    for name, a, b in zip(every._fields, every, some, strict=True):
        a, b = np.asarray(a), np.asarray(b)
        np.testing.assert_array_equal(a[chosen], b[chosen], err_msg=name)
        if name in ("num_steps", "coarse_steps"):
            assert (b[~chosen] == 0).all() and (a[~chosen] > 0).any()
        else:
            assert np.isnan(b[~chosen]).all()


def test_scores_prefer_the_true_hypothesis_and_combined_is_the_sum():
    rgb, depth, missing, centroid = _frame()
    hyps = [[boxes_from_layout(PART)], [boxes_from_layout(OTHER)], []]
    kw = {"rgb": rgb, "depth": depth, "num_rotations": R}
    both = hs.score_hypotheses(hyps, centroid, missing, modality="combined", **kw)
    by_rgb = hs.score_hypotheses(hyps, centroid, missing, modality="rgb", **kw)
    by_depth = hs.score_hypotheses(hyps, centroid, missing, modality="depth", **kw)
    np.testing.assert_allclose(both.log_lik, by_rgb.log_lik + by_depth.log_lik)
    assert int(np.argmax(by_rgb.log_lik)) == 0
    assert by_rgb.log_lik[2] < by_rgb.log_lik[0]  # the true template explains the blocks
    assert by_rgb.segments[0].tolist() == [0] and by_rgb.segments[2].size == 0
    # eq. 2 of the empty state, by hand: zero template everywhere.
    n = rgb.size
    empty = -0.5 * np.sum(rgb**2) - 0.5 * n * np.log(2 * np.pi)
    assert by_rgb.log_lik[2] == pytest.approx(empty, rel=1e-6)
    # no segment at all: every sub-part lies on the bare table and pays its template energy
    none = hs.score_hypotheses(hyps, np.zeros((0, 2)), missing, modality="rgb", **kw)
    for h, hyp in enumerate(hyps):
        energy = sum(float(np.sum(np.asarray(_template(b)) ** 2)) for b in hyp)
        assert none.log_lik[h] == pytest.approx(empty - 0.5 * energy, rel=1e-6)
    assert none.segments[0].tolist() == [-1] and np.isnan(none.poses[0]).all()


def _template(boxes):
    return res.render_parts([boxes], res.grid_size_px(boxes), "rgb")[0]


@pytest.mark.slow
def test_an_extra_sub_part_pays_unless_it_can_hide_under_a_hand():
    """A hypothesis with a sub-part that the frame does not show: on the bare table it costs its
    whole template energy (eq. 2); under an occluder large enough to cover it, nothing."""
    rgb, _, missing, centroid = _frame()
    single = boxes_from_layout({1: P(0.0, 0.0, 0.0, 0)})  # a lone green 2x2, not in the frame
    hyps = [[boxes_from_layout(PART)], [boxes_from_layout(PART), single]]
    kw = {"rgb": rgb, "num_rotations": R}
    shown = hs.score_hypotheses(hyps, centroid, missing, **kw)
    energy = float(np.sum(np.asarray(_template(single)) ** 2))
    assert shown.log_lik[1] - shown.log_lik[0] == pytest.approx(-0.5 * energy, rel=1e-6)
    assert shown.segments[1].tolist() == [0, -1] and np.isnan(shown.poses[1][1]).all()
    hand = missing.copy()
    hand[2:34, 66:96] = True  # a hand away from the blocks, larger than the 2x2's top
    occluder = np.array([[80.5, 17.5]])
    hidden = hs.score_hypotheses(hyps, centroid, hand, occluders=occluder, **kw)
    assert hidden.segments[1].tolist() == [0, 1]
    gap = hidden.log_lik[1] - hidden.log_lik[0]
    assert -1e-3 * energy <= gap <= 0.0


def _cover(boxes, pose):
    """``(H, W)`` bool: the image pixels whose centre maps into a covered pixel of the template
    of ``boxes`` at ``pose`` (inverse mapping, rounded to the template grid)."""
    template = np.asarray(_template(boxes)).any(-1)
    c = (template.shape[0] - 1) / 2
    ys, xs = np.mgrid[0 : SHAPE[0], 0 : SHAPE[1]]
    dx, dy = xs - pose[1], ys - pose[2]
    u = np.cos(pose[0]) * dx + np.sin(pose[0]) * dy
    v = -np.sin(pose[0]) * dx + np.cos(pose[0]) * dy
    col, row = np.rint(u + c).astype(int), np.rint(v + c).astype(int)
    inside = (col >= 0) & (col < template.shape[1]) & (row >= 0) & (row < template.shape[0])
    return inside & template[np.clip(row, 0, len(template) - 1), np.clip(col, 0, len(template) - 1)]


@pytest.mark.slow
def test_lazy_occluders_score_as_registering_every_sub_part_at_every_occluder(monkeypatch):
    """Occluder gains are registered only where an assignment bounded by their cap (0) would
    use them: every hypothesis scores as the best of every choice of distinct places (segments,
    capped occluders, the table) without collisions, with every distinct sub-part registered
    from every segment and every occluder, and fewer pairs solved. The reference finds
    collisions on image masks of the templates (each image pixel mapped back to the template
    grid), not on the scorer's rounded template pixels."""
    rgb, _, missing, centroid = _frame()
    hand = missing.copy()
    hand[2:34, 66:96] = True  # covers a 2x2, not a 2x4
    hand[50:72, 0:40] = True  # at the border: covers the 2x4s too
    hand[60:64, 60:70] = True  # covers nothing
    occluders = np.array([[80.5, 17.5], [19.5, 60.5], [64.5, 61.5]])
    centroids = np.concatenate([centroid, [[60.0, 14.0]]])
    single = {1: P(0.0, 0.0, 0.0, 0)}
    wide = {4: P(0.0, 0.0, 0.0, 0), 5: P(32.0, 0.0, 0.0, 0)}
    layouts = [[PART], [PART, single], [PART, single, OTHER], [single], [wide, single, OTHER],
               [], [OTHER, PART, single, wide]]  # fmt: skip
    hyps = [[boxes_from_layout(p) for p in hyp] for hyp in layouts]
    solved = []
    register = reg.register

    def counting(*args, pairs=None, **kwargs):
        solved.append(int(np.sum(pairs)))
        return register(*args, pairs=pairs, **kwargs)

    monkeypatch.setattr(hs, "register", counting)  # as score_hypotheses calls it
    scores = hs.score_hypotheses(hyps, centroids, hand, rgb=rgb, num_rotations=R,
                                  occluders=occluders)  # fmt: skip
    monkeypatch.undo()
    starts = np.concatenate([centroids, occluders])
    distinct = {hs._part_key(b): b for hyp in hyps for b in hyp}
    every = {}  # per distinct sub-part: its gains from every start and its template energy
    for key, b in distinct.items():
        r = reg.register(rgb, hand, _template(b)[None], starts, num_rotations=R)
        energy = np.sum(np.asarray(_template(b), np.float64) ** 2)
        every[key] = (np.asarray(r.sse_zero - r.sse, np.float64)[0], energy, np.asarray(r.pose)[0])
    image = np.asarray(rgb, np.float32)  # as the scorer holds it
    e0, n = np.sum(~hand[..., None] * image**2), 3 * np.sum(~hand)
    collisions_matter = False
    for h, hyp in enumerate(hyps):
        total = free = 0.0
        if hyp:
            keys = [hs._part_key(b) for b in hyp]
            total = free = -np.inf
            for choice in itertools.product(range(-1, len(starts)), repeat=len(hyp)):
                on = [(i, c) for i, c in enumerate(choice) if c >= 0]
                if len({c for _, c in on}) < len(on):
                    continue
                masks = [_cover(hyp[i], every[keys[i]][2][c]) for i, c in on]
                value = sum(
                    -every[k][1] if c < 0
                    else every[k][0][c] if c < len(centroids) else min(every[k][0][c], 0.0)
                    for k, c in zip(keys, choice, strict=True)
                )  # fmt: skip
                free = max(free, value)
                if not any(np.sum(a & b) > placement.COLLISION_SHARE * min(a.sum(), b.sum())
                           for a, b in itertools.combinations(masks, 2)):  # fmt: skip
                    total = max(total, value)
            collisions_matter |= total < free - 1.0
        expected = -0.5 * (e0 - total) - 0.5 * n * np.log(2 * np.pi)
        assert scores.log_lik[h] == pytest.approx(expected, rel=1e-9)
    assert collisions_matter  # some hypothesis' best choice without the rule explains pixels twice
    assert any((seg >= len(centroids)).any() for seg in scores.segments)
    assert 0 < sum(solved) - len(distinct) * len(centroids) < len(distinct) * len(occluders)


def test_two_sub_parts_cannot_explain_the_same_blocks():
    """Depth cannot tell a stack from another of the same shape: a hypothesis with a second
    such sub-part, registered from a second centroid on the same blocks, would explain their
    pixels twice. The collision rule puts it on the bare table instead, where it pays its
    whole template energy (eq. 2)."""
    _, depth, missing, centroid = _frame()
    centroids = np.concatenate([centroid, centroid + [[5.0, 3.0]]])
    twin = {5: P(0.0, 0.0, 0.0, 0), 3: P(16.0, 0.0, 19.2, 0)}  # green 2x4, yellow 2x2 on it
    hyps = [[boxes_from_layout(PART)], [boxes_from_layout(PART), boxes_from_layout(twin)]]
    scores = hs.score_hypotheses(hyps, centroids, missing, depth=depth, modality="depth",
                                  num_rotations=R)  # fmt: skip
    twin_boxes = boxes_from_layout(twin)
    template = res.render_parts([twin_boxes], res.grid_size_px(twin_boxes), "depth")
    energy = float(np.sum(np.asarray(template, np.float64) ** 2))
    gap = scores.log_lik[1] - scores.log_lik[0]
    assert gap == pytest.approx(-energy / (2 * hs.SIGMA2["depth"]), rel=1e-3)
    assert sorted(scores.segments[1].tolist())[0] == -1


def test_a_template_off_the_image_pays_as_on_the_bare_table():
    """Past the border the image is bare table: a template registered from a start off the
    image (where the residual is flat) keeps its pose and removes minus its whole energy."""
    rgb, _, missing, _ = _frame()
    template = _template(boxes_from_layout(PART))
    far = np.array([[-200.0, 300.0]])
    result = reg.register(rgb, missing, template[None], far, num_rotations=R)
    energy = float(np.sum(np.asarray(template, np.float64) ** 2))
    gain = float(result.sse_zero[0, 0] - result.sse[0, 0])
    assert gain == pytest.approx(-energy, rel=1e-5)
    np.testing.assert_allclose(np.asarray(result.pose[0, 0, 1:]), far[0], atol=1e-3)


@pytest.mark.slow
def test_a_sub_part_cannot_hide_off_the_image_beside_a_hand():
    """An occluder at the top border too thin to cover the sub-part: sliding the template past
    the border no longer hides it, so the extra sub-part pays most of its energy."""
    rgb, _, missing, centroid = _frame()
    single = boxes_from_layout({1: P(0.0, 0.0, 0.0, 0)})
    hyps = [[boxes_from_layout(PART)], [boxes_from_layout(PART), single]]
    hand = missing.copy()
    hand[0:4, 60:96] = True  # a hand reaching in from the top edge, 4 rows deep
    scores = hs.score_hypotheses(hyps, centroid, hand, occluders=np.array([[78.0, 1.5]]),
                                  rgb=rgb, num_rotations=R)  # fmt: skip
    energy = float(np.sum(np.asarray(_template(single), np.float64) ** 2))
    gap = scores.log_lik[1] - scores.log_lik[0]
    assert -0.5 * energy - 1e-6 * energy <= gap <= -0.25 * energy


@pytest.mark.slow
def test_scorer_equals_registering_each_hypothesis_on_its_own():
    """Distinct sub-parts registered once, grouped by grid size, give every hypothesis the
    score, segments and poses of registering its own sub-parts alone (eq. 2 by hand)."""
    rgb, _, missing, centroid = _frame()
    centroids = np.concatenate([centroid, [[20.0, 60.0]]])
    single = {1: P(0.0, 0.0, 0.0, 0)}  # a lone green 2x2: a smaller grid
    wide = {4: P(0.0, 0.0, 0.0, 0), 5: P(32.0, 0.0, 0.0, 0)}  # two 2x4s: a larger grid
    layouts = [[PART], [OTHER], [PART, single], [], [single], [wide, PART], [PART]]
    hyps = [[boxes_from_layout(p) for p in hyp] for hyp in layouts]
    assert len({res.grid_size_px(b) for hyp in hyps for b in hyp}) == 3
    scores = hs.score_hypotheses(hyps, centroids, missing, rgb=rgb, num_rotations=R)
    n = rgb.size
    e0 = np.sum(rgb**2)
    for h, hyp in enumerate(hyps):
        total, seg, pose = 0.0, np.full(len(hyp), -1), np.full((len(hyp), 3), np.nan)
        if hyp:
            results = [
                reg.register(
                    rgb,
                    missing,
                    res.render_parts([b], res.grid_size_px(b), "rgb"),
                    centroids,
                    num_rotations=R,
                )
                for b in hyp
            ]
            gain = np.stack([np.asarray(r.sse_zero - r.sse, np.float64)[0] for r in results])
            rows, cols = linear_sum_assignment(-gain)
            seg[rows] = cols
            pose[rows] = [
                np.asarray(results[i].pose[0, k]) for i, k in zip(rows, cols, strict=True)
            ]
            total = gain[rows, cols].sum()
        expected = -0.5 * (e0 - total) - 0.5 * n * np.log(2 * np.pi)
        assert scores.log_lik[h] == pytest.approx(expected, rel=1e-9)
        np.testing.assert_array_equal(scores.segments[h], seg)
        np.testing.assert_allclose(scores.poses[h], pose, rtol=0, atol=1e-6)
    assert scores.log_lik[0] == scores.log_lik[6]  # the same state scores the same


def test_no_retrace_for_a_second_frame_of_the_same_shapes(templates, trace_counter):
    _, t = templates
    traces = trace_counter(reg, "_sample")
    rgb, _, missing, centroid = _frame(seed=1)
    reg.register(rgb, missing, t, centroid, num_rotations=R)
    first = len(traces)
    rgb, _, missing, centroid = _frame(pose=TRUE_POSE + [0.5, 3.0, -2.0], seed=2)
    reg.register(rgb, missing, t, centroid, num_rotations=R)
    assert len(traces) == first


def test_bad_input_is_rejected(templates):
    _, t = templates
    rgb, _, missing, centroid = _frame()
    with pytest.raises(ValueError, match="missing"):
        reg.register(rgb, missing.astype(float), t, centroid)
    with pytest.raises(ValueError, match="missing"):
        reg.register(rgb, missing[:10], t, centroid)
    with pytest.raises(ValueError, match="templates"):
        reg.register(rgb, missing, t[..., :1], centroid)
    with pytest.raises(ValueError, match="centroids"):
        reg.register(rgb, missing, t, np.array([[np.nan, 1.0]]))
    with pytest.raises(ValueError, match="num_rotations"):
        reg.register(rgb, missing, t, centroid, num_rotations=0)
    with pytest.raises(ValueError, match="even grid side"):
        reg.register(rgb, missing, t[:, 1:, 1:], centroid)
    with pytest.raises(ValueError, match="coarse_to_fine"):
        reg.register(rgb, missing, t, centroid, coarse_to_fine="yes")
    for threads in (0, 1.5, "2"):
        with pytest.raises(ValueError, match="threads: expected"):
            reg.register(rgb, missing, t, centroid, threads=threads)
    with pytest.raises(ValueError, match="depth"):
        hs.score_hypotheses(
            [[boxes_from_layout(PART)]], centroid, missing, rgb=rgb, modality="combined"
        )
    with pytest.raises(ValueError, match="hypotheses"):
        hs.score_hypotheses([["not boxes"]], centroid, missing, rgb=rgb)
    with pytest.raises(ValueError, match="occluders"):
        hs.score_hypotheses([[boxes_from_layout(PART)]], centroid, missing, rgb=rgb,
                             occluders=np.zeros((2, 3)))  # fmt: skip
    with pytest.raises(ValueError, match="cost"):
        placement.assign(np.array([[1.0, np.inf]]))
