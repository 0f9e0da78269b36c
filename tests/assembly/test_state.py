"""Tests of jaxpose.assembly.state: edge labels, canonical states, actions, layouts, JSON.

The independent references are scipy rotations, numpy 4x4 matrices and a brute-force world
model built from the blocks' stud positions (a block occupies the stud cells it carries; two
blocks collide when they share a cell on one level and engage when their cells overlap one
level apart), normalised over the four quarter turns and all translations.
"""

import functools
import json
import pickle

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from jaxpose.assembly.actions import (
    connect,
    disconnect,
    engaging_labels,
    placement_label,
    sub_part_motion,
)
from jaxpose.assembly.blocks import BRICK_HEIGHT_MM, LIBRARY, block_index
from jaxpose.assembly.lattice import BlockPlacement, EdgeLabel
from jaxpose.assembly.state import (
    EMPTY,
    AssemblyState,
    components,
    edges_with_poses,
    layout,
    state_from_json,
    state_to_json,
)
from jaxpose.assembly.state_space import TARGET_MODELS, build_actions
from jaxpose.core.rigid import SE3

R2, G2, B2, Y2, R4, G4, B4, Y4 = range(8)
TARGETS = {t.name: t for t in TARGET_MODELS}


# ----------------------------------------------------------------------------- references


QUARTER_TURNS = Rotation.from_euler("z", [[0], [90], [180], [270]], degrees=True).as_matrix()


def label_matrix(dx, dy, turns, level):
    """The 4x4 pose of a label, built from scipy (independent of jaxpose.core.rigid)."""
    m = np.eye(4)
    m[:3, :3] = QUARTER_TURNS[turns]
    m[:3, 3] = (16.0 * dx, 16.0 * dy, BRICK_HEIGHT_MM * level)
    return m


def placement_matrix(p):
    m = label_matrix(0, 0, p.quarter_turns, 0)
    m[:3, 3] = (p.x_mm, p.y_mm, p.z_mm)
    return m


def stud_cells(library, block, matrix):
    """{(x mm, y mm, level)} of the stud cells a block covers when placed by ``matrix``."""
    studs = stud_positions(library[block])
    world = np.rint(studs @ matrix[:2, :2].T + matrix[:2, 3]).astype(int).tolist()
    level = round(matrix[2, 3] / BRICK_HEIGHT_MM)
    return {(x, y, level) for x, y in world}


@functools.cache
def stud_positions(block_type):
    return block_type.stud_positions_mm()[:, :2].astype(np.float64)


def world_key(library, matrices):
    """The occupied cells per block, normalised over quarter turns and translations."""
    cells = [(b, *c) for b, m in matrices.items() for c in stud_cells(library, b, m)]
    best = None
    for k in range(4):
        rotated = []
        for b, x, y, z in cells:
            for _ in range(k):
                x, y = -y, x
            rotated.append((b, x, y, z))
        lows = [min(c[i] for c in rotated) for i in (1, 2, 3)]
        key = tuple(sorted((b, x - lows[0], y - lows[1], z - lows[2]) for b, x, y, z in rotated))
        best = key if best is None or key < best else best
    return best


def layout_matrices(state):
    return {b: placement_matrix(p) for part in layout(state) for b, p in part.items()}


def check_layout_reproduces_edges(state):
    mats = layout_matrices(state)
    for a, b, label in state.edges:
        relative = np.linalg.inv(mats[a]) @ mats[b]
        np.testing.assert_allclose(relative, label_matrix(*astuple(label)), atol=1e-9)
        np.testing.assert_allclose(np.asarray(label.to_se3().as_matrix()), relative, atol=1e-4)


def astuple(label):
    return (label.dx, label.dy, label.turns, label.level)


def find(parent, x):
    while parent.get(x, x) != x:
        x = parent[x]
    return x


def build(target_state, order=None):
    state = AssemblyState(target_state.library)
    for a, b, label in build_actions(target_state, order):
        state = connect(state, a, b, label)
    return state


# ----------------------------------------------------------------------------- labels


def test_label_se3_round_trip_against_scipy():
    for dx in (-3, 0, 2):
        for dy in (-1, 0, 1):
            for turns in range(4):
                for level in (1, -1):
                    label = EdgeLabel(dx, dy, turns, level)
                    pose = label.to_se3()
                    expected = label_matrix(dx, dy, turns, level)
                    np.testing.assert_allclose(np.asarray(pose.as_matrix()), expected, atol=1e-5)
                    assert EdgeLabel.from_se3(pose) == label
                    inverse = label.inverse()
                    np.testing.assert_allclose(
                        label_matrix(*astuple(inverse)), np.linalg.inv(expected), atol=1e-9
                    )
                    assert inverse.inverse() == label


def test_from_se3_rounds_within_tolerance_and_rejects_off_lattice():
    exact = label_matrix(1, -1, 3, 1)
    wobble = np.eye(4)
    wobble[:3, :3] = Rotation.from_rotvec([0.01, 0.0, 0.005]).as_matrix()
    noisy = exact @ wobble
    noisy[:3, 3] += (0.4, -0.3, 0.2)
    assert EdgeLabel.from_se3(SE3.from_matrix(noisy)) == EdgeLabel(1, -1, 3, 1)
    with pytest.raises(ValueError, match="off the stud lattice"):
        EdgeLabel.from_se3(SE3.from_matrix(noisy), atol_mm=0.1)
    tilted = exact.copy()
    tilted[:3, :3] = tilted[:3, :3] @ Rotation.from_euler("x", 10, degrees=True).as_matrix()
    with pytest.raises(ValueError, match="rad from the nearest quarter turn"):
        EdgeLabel.from_se3(SE3.from_matrix(tilted))
    with pytest.raises(ValueError, match="one brick height"):
        EdgeLabel.from_se3(SE3.from_matrix(label_matrix(0, 0, 0, 2)))
    with pytest.raises(ValueError, match="single SE3"):
        EdgeLabel.from_se3(SE3.identity((2,)))


@pytest.mark.parametrize(
    "args, field", [((0.5, 0), "dx"), ((0, 0, 4), "turns"), ((0, 0, 0, 0), "level")]
)
def test_label_rejects_bad_fields(args, field):
    with pytest.raises(ValueError, match=f"^{field}:"):
        EdgeLabel(*args)


# ----------------------------------------------------------------------------- canonical form


@pytest.mark.parametrize("name", list(TARGETS))
def test_random_build_orders_give_the_same_state(name):
    target = TARGETS[name].state
    rng = np.random.default_rng(len(name))
    keys = set()
    for _ in range(6):
        order = list(rng.permutation(target.blocks))
        built = build(target, [int(b) for b in order])
        assert built == target and hash(built) == hash(target)
        keys.add(built.canonical_key())
    assert keys == {target.canonical_key()}
    check_layout_reproduces_edges(target)


@pytest.mark.parametrize("name", ["bridge", "wall"])
def test_edge_direction_and_redundancy_do_not_matter(name):
    target = TARGETS[name].state
    edges = list(target.edges)
    flipped = [
        (b, a, label.inverse()) if i % 2 else (a, b, label) for i, (a, b, label) in enumerate(edges)
    ]
    assert AssemblyState.from_edges(flipped) == target
    # a spanning tree of the edges is completed to every engaged pair
    tree, joined = [], {}
    for a, b, label in edges:
        root_a, root_b = find(joined, a), find(joined, b)
        if root_a != root_b:
            joined[root_a] = root_b
            tree.append((a, b, label))
    assert len(tree) == len(target.blocks) - 1
    rebuilt = AssemblyState.from_edges(tree)
    assert rebuilt == target and rebuilt.edges == target.edges


def test_absolute_pose_of_a_sub_part_does_not_matter():
    target = TARGETS["steps"].state
    (part,) = layout(target)
    motion = label_matrix(5, -3, 1, 0)
    moved = {}
    for block, p in part.items():
        m = motion @ placement_matrix(p)
        turns = round(np.degrees(np.arctan2(m[1, 0], m[0, 0])) / 90) % 4
        moved[block] = BlockPlacement(m[0, 3], m[1, 3], m[2, 3] + 3 * BRICK_HEIGHT_MM, turns)
    assert AssemblyState.from_layout([moved]) == target
    assert AssemblyState.from_layout(layout(target)) == target


def test_different_poses_and_different_colours_differ():
    on_top = connect(EMPTY, R4, B4, EdgeLabel(1, 0, 0))
    assert on_top != connect(EMPTY, R4, B4, EdgeLabel(2, 0, 0))
    assert on_top != connect(EMPTY, R4, B4, EdgeLabel(1, 0, 1))
    assert on_top != connect(EMPTY, B4, R4, EdgeLabel(1, 0, 0))  # which one is on top
    assert on_top != connect(EMPTY, R4, G4, EdgeLabel(1, 0, 0))  # same shape, other colour
    assert on_top != connect(EMPTY, G4, B4, EdgeLabel(1, 0, 0))
    # physically identical placements are one state: a 2x2 at any turn, a 2x4 at a half turn,
    # and the mirror offset on a lone 2x4 base (the base turned round)
    small = {connect(EMPTY, R4, R2, EdgeLabel(1, 0, t)) for t in range(4)}
    assert len(small) == 1
    assert connect(EMPTY, R2, R4, EdgeLabel(0, 1, 1)) == connect(EMPTY, R2, R4, EdgeLabel(0, 1, 3))
    assert connect(EMPTY, R4, R2, EdgeLabel(1, 0, 0)) == connect(EMPTY, R4, R2, EdgeLabel(-1, 0, 0))
    # ... but not once a third block breaks the symmetry
    base = connect(EMPTY, R4, R2, EdgeLabel(1, 0, 0))
    (part,) = layout(base)
    offset = round(part[R2].x_mm / 16)
    left = connect(base, R4, B2, EdgeLabel(-offset, 0, 0))
    assert len(left.edges) == 2
    with pytest.raises(ValueError, match="same volume"):
        connect(base, R4, B2, EdgeLabel(offset, 0, 0))


def test_connect_reversed_label_is_the_same_action():
    s = TARGETS["tower"].state
    for lower, block, label in [(Y2, R4, EdgeLabel(0, 1, 1, 1)), (R2, B4, EdgeLabel(1, 0, 0, -1))]:
        assert connect(s, lower, block, label) == connect(s, block, lower, label.inverse())


# ----------------------------------------------------------------------------- validity


def test_collisions_and_disengaged_placements_are_rejected():
    s = connect(EMPTY, R4, R2, EdgeLabel(-1, 0, 0))
    (part,) = layout(s)
    taken = EdgeLabel(round(part[R2].x_mm / 16), 0, 0)  # where the red 2x2 sits, in R4's frame
    with pytest.raises(ValueError, match="blocks 0 and 1 would occupy the same volume"):
        connect(s, R4, G2, taken)
    with pytest.raises(ValueError, match="do not overlap"):
        connect(s, R2, G2, EdgeLabel(2, 0, 0))
    # a whole sub-part moved into an occupied place
    other = connect(EMPTY, B4, G2, EdgeLabel(0, 0, 0))
    joined = AssemblyState.from_edges(list(s.edges) + list(other.edges))
    with pytest.raises(ValueError, match="same volume"):
        connect(joined, R4, G2, taken)
    with pytest.raises(ValueError, match="already in the same sub-part"):
        connect(s, R4, R2, EdgeLabel(1, 0, 0))


def test_from_edges_rejects_inconsistent_cycles_and_collisions():
    edges = list(TARGETS["wall"].state.edges)
    cycle_edge = next(
        i
        for i, (a, b, _) in enumerate(edges)
        if (a, b) not in {(x, y) for x, y, _ in build_actions(TARGETS["wall"].state)}
    )
    a, b, label = edges[cycle_edge]
    edges[cycle_edge] = (a, b, EdgeLabel(label.dx + 1, label.dy, label.turns, label.level))
    with pytest.raises(ValueError, match="inconsistent around a cycle"):
        AssemblyState.from_edges(edges)
    with pytest.raises(ValueError, match=r"edges\[1\]: blocks 4 and 1 do not overlap"):
        AssemblyState.from_edges([(R4, R2, EdgeLabel(0, 0, 0)), (R4, G2, EdgeLabel(3, 0, 0))])
    with pytest.raises(ValueError, match="same volume"):
        AssemblyState.from_edges([(R4, R2, EdgeLabel(1, 0, 0)), (R4, G2, EdgeLabel(1, 0, 1))])
    with pytest.raises(ValueError, match=r"edges\[0\]: a block cannot be joined to itself"):
        AssemblyState.from_edges([(R4, R4, EdgeLabel(0, 0, 0))])
    with pytest.raises(ValueError, match=r"edges\[0\]: expected an EdgeLabel"):
        AssemblyState.from_edges([(R4, R2, (0, 0, 0, 1))])
    with pytest.raises(ValueError, match=r"layouts\[0\]: the blocks form 2 separate sub-parts"):
        AssemblyState.from_layout(
            [{R2: BlockPlacement.on_lattice(0, 0, 0, 0), G2: BlockPlacement.on_lattice(2, 0, 0, 0)}]
        )
    with pytest.raises(ValueError, match="not on the stud lattice"):
        AssemblyState.from_layout(
            [{R2: BlockPlacement(0.0, 0.0, 0.0, 0), G2: BlockPlacement(8.0, 0.0, 19.2, 0)}]
        )


# ----------------------------------------------------------------------------- actions


def test_connect_then_disconnect_is_the_identity():
    rng = np.random.default_rng(0)
    checked = 0
    for target in TARGET_MODELS:
        state = EMPTY
        for a, b, label in target.actions:
            # a new block onto any block of the current state, where it touches just one
            for below in state.blocks:
                loose = [x for x in range(8) if x not in state.blocks]
                if not loose:
                    break
                new = int(rng.choice(loose))
                labels = engaging_labels(LIBRARY[below], LIBRARY[new])
                pick = labels[int(rng.integers(len(labels)))]
                try:
                    after = connect(state, below, new, pick)
                except ValueError:
                    continue
                check_layout_reproduces_edges(after)
                if len(after.edges) == len(state.edges) + 1:
                    assert disconnect(after, below, new) == state
                    assert disconnect(after, new, below) == state
                    checked += 1
            state = connect(state, a, b, label)
    assert checked > 20
    # joining two sub-parts and separating them again
    pillars = connect(connect(EMPTY, R2, G2, EdgeLabel(0, 0, 0)), B2, Y2, EdgeLabel(0, 0, 0))
    assert len(components(pillars)) == 2
    assert pillars == connect(
        connect(EMPTY, B2, Y2, EdgeLabel(0, 0, 0)), R2, G2, EdgeLabel(0, 0, 0)
    )
    joined = connect(pillars, G2, R4, EdgeLabel(2, 0, 0))
    # labels are read in the frames of layout(state): put the second pillar under the end of
    # the red 2x4 that is away from the first one
    (part,) = [p for p in layout(joined) if R4 in p]
    assert part[R4].quarter_turns == part[G2].quarter_turns == 0 and part[R4].y_mm == 0
    away = 1 if part[R4].x_mm > part[G2].x_mm else -1
    bridge = connect(joined, R4, Y2, EdgeLabel(2 * away, 0, 0, -1))
    assert bridge == TARGETS["bridge"].state
    assert disconnect(bridge, R4, Y2) == joined


def test_disconnect_splits_sub_parts():
    tower = TARGETS["tower"].state  # red, green, blue, yellow 2x2 from the bottom
    halves = disconnect(tower, G2, B2)
    assert components(halves) == ((R2, G2), (B2, Y2))
    assert all(p.z_mm in (0.0, BRICK_HEIGHT_MM) for part in layout(halves) for p in part.values())
    top = disconnect(tower, R2, G2)  # the red brick is left alone: back in the pile
    assert components(top) == ((G2, B2, Y2),)
    assert top.component_of(R2) is None
    assert disconnect(disconnect(halves, R2, G2), B2, Y2) == EMPTY
    wall = TARGETS["wall"].state
    cycle = [
        (a, b)
        for a, b, _ in wall.edges
        if (a, b) not in {(x, y) for x, y, _ in build_actions(wall)}
    ]
    with pytest.raises(ValueError, match="also joined through other blocks"):
        disconnect(wall, *cycle[0])
    with pytest.raises(ValueError, match="not directly connected"):
        disconnect(tower, R2, Y2)
    with pytest.raises(ValueError, match="not connected"):
        disconnect(halves, G2, B2)


def test_layout_root_and_edges():
    for target in TARGET_MODELS:
        (part,) = layout(target.state)
        lowest = min(p.z_mm for p in part.values())
        root = min(b for b, p in part.items() if p.z_mm == lowest)
        assert lowest == 0.0 and part[root] == BlockPlacement(0.0, 0.0, 0.0, 0)
        assert all(p.quarter_turns < LIBRARY[b].turn_period for b, p in part.items())
        check_layout_reproduces_edges(target.state)
        assert components(target.state) == (tuple(sorted(part)),)


def test_sub_part_motion_tracks_a_sub_part_across_an_action():
    steps = TARGETS["steps"].state
    before = AssemblyState.from_edges(
        [e for e in steps.edges if Y2 not in e[:2] and R2 not in e[:2]]
    )
    after = connect(before, G4, Y2, placement_label(before, steps, G4, Y2))
    motion = placement_matrix(sub_part_motion(before, after, G4))
    mats_before, mats_after = layout_matrices(before), layout_matrices(after)
    for block in before.blocks:
        assert stud_cells(LIBRARY, block, motion @ mats_before[block]) == stud_cells(
            LIBRARY, block, mats_after[block]
        )
    with pytest.raises(ValueError, match="laid out differently"):
        sub_part_motion(connect(EMPTY, R4, G4, EdgeLabel(3, 0, 0)), steps, R4)


# ----------------------------------------------------------------------------- enumeration


def test_enumeration_canonical_keys_match_world_configurations():
    """All states of <= 3 blocks of a reduced library reachable from EMPTY: equal canonical
    keys exactly when the stud-cell worlds are equal up to a planar rigid motion, and connect
    fails exactly when the reference world says the placement is impossible."""
    library = (LIBRARY[R2], LIBRARY[B2], LIBRARY[R4])  # two 2x2 differing in colour, one 2x4
    empty = AssemblyState(library)
    labels = [
        (dx, dy, t, lv)
        for dx in range(-3, 4)
        for dy in range(-3, 4)
        for t in range(4)
        for lv in (1, -1)
    ]
    label_mats = [label_matrix(*label) for label in labels]
    key_to_world, world_to_key = {(): ()}, {(): ()}
    frontier = [empty]
    for _ in range(2):
        found = []
        for state in frontier:
            mats = layout_matrices(state)
            anchors = state.blocks or (0, 1, 2)
            for a in anchors:
                for b in range(3):
                    if b == a or b in state.blocks:
                        continue
                    base = mats.get(a, np.eye(4))
                    others = {x: m for x, m in mats.items()} | {a: base}
                    occupied = {c for x, m in others.items() for c in stud_cells(library, x, m)}
                    cells_a = stud_cells(library, a, base)
                    for (dx, dy, t, lv), relative in zip(labels, label_mats, strict=True):
                        mb = base @ relative
                        cells_b = stud_cells(library, b, mb)
                        engages = any((x, y, z - lv) in cells_a for x, y, z in cells_b)
                        possible = engages and not (cells_b & occupied)
                        try:
                            new = connect(state, a, b, EdgeLabel(dx, dy, t, lv))
                        except ValueError:
                            assert not possible, (state, a, b, (dx, dy, t, lv))
                            continue
                        assert possible, (state, a, b, (dx, dy, t, lv))
                        world = world_key(library, others | {b: mb})
                        key = new.canonical_key()
                        assert key_to_world.setdefault(key, world) == world
                        assert world_to_key.setdefault(world, key) == key
                        # the layout of the new state is the same world
                        assert world_key(library, layout_matrices(new)) == world
                        found.append(new)
        frontier = list(dict.fromkeys(found))
    assert len(key_to_world) == len(world_to_key) > 100


# ----------------------------------------------------------------------------- JSON and errors


def test_json_and_pickle_round_trip():
    for state in [EMPTY] + [t.state for t in TARGET_MODELS]:
        text = json.dumps(state_to_json(state))
        assert state_from_json(json.loads(text)) == state
        copy = pickle.loads(pickle.dumps(state))
        assert copy == state and copy.edges == state.edges
    edge = edges_with_poses(TARGETS["cross_stack"].state)[0]
    assert edge["a_name"] == "red_2x4" and edge["b_name"] == "blue_2x4"
    np.testing.assert_allclose(edge["translation_mm"], [0.0, 0.0, 19.2])
    np.testing.assert_allclose(
        edge["rotation_wxyz"],
        np.roll(Rotation.from_euler("z", 90, degrees=True).as_quat(), 1),
    )


def test_json_errors_name_the_field():
    data = state_to_json(TARGETS["tower"].state)
    bad = json.loads(json.dumps(data))
    bad["edges"][1]["b_name"] = "red_2x4"
    with pytest.raises(ValueError, match=r"state.edges\[1\].b_name"):
        state_from_json(bad)
    bad = json.loads(json.dumps(data))
    bad["edges"][0]["translation_mm"] = [0.0, 16.0, 19.2]
    with pytest.raises(ValueError, match=r"state.edges\[0\].translation_mm: expected"):
        state_from_json(bad)
    bad = json.loads(json.dumps(data))
    del bad["edges"][2]["level"]
    with pytest.raises(ValueError, match=r"video.edges\[2\]: missing field"):
        state_from_json(bad, source="video")
    bad = json.loads(json.dumps(data))
    bad["edges"][0]["quarter_turns"] = 7
    with pytest.raises(ValueError, match=r"state.edges\[0\].turns: expected a quarter-turn"):
        state_from_json(bad)
    bad = json.loads(json.dumps(data))
    bad["edges"][0]["a"] = 12
    with pytest.raises(ValueError, match=r"state.edges\[0\].a: expected a block id in \[0, 8\)"):
        state_from_json(bad)
    with pytest.raises(ValueError, match="expected an object with an 'edges' list"):
        state_from_json([])


def test_action_bad_input():
    tower = TARGETS["tower"].state
    with pytest.raises(ValueError, match="^state: expected an AssemblyState"):
        connect("tower", R2, G2, EdgeLabel(0, 0, 0))
    with pytest.raises(ValueError, match=r"^b: expected a block id in \[0, 8\)"):
        connect(tower, R2, 8, EdgeLabel(0, 0, 0))
    with pytest.raises(ValueError, match="^a: expected an integer"):
        connect(tower, 1.0, R4, EdgeLabel(0, 0, 0))
    with pytest.raises(ValueError, match="^b: cannot connect block 4 to itself"):
        connect(tower, R4, R4, EdgeLabel(0, 0, 0))
    with pytest.raises(ValueError, match="^label: expected an EdgeLabel"):
        connect(tower, Y2, R4, (0, 0, 0, 1))
    with pytest.raises(ValueError, match="^b: blocks 4 and 5 are not connected"):
        disconnect(tower, R4, G4)
    with pytest.raises(AttributeError, match="immutable"):
        tower.library = ()
    assert block_index("yellow_2x4") == Y4
