"""Assembly representation of paper 003 (sec. 3): DUPLO blocks, state graphs, actions, state spaces.

Submodules:

    rig          facts of paper 003's capture rig in one place: ``RIG_INTRINSICS``
                 (``Intrinsics``), ``FOCAL_PX``, ``CAMERA_HEIGHT_MM``, ``FPS``, block ``COLOURS``;
                 read by the estimators and the test world alike.
    blocks       ``BlockType`` (stud counts, colour, sizes in mm, stud positions), the block
                 ``LIBRARY`` of the test world (2x2 and 2x4 bricks in the four saturated colours
                 of sec. 5.3.1) and the on-disk block-library file.
    lattice      ``EdgeLabel`` (a relative pose on the stud lattice, to and from ``SE3``) and
                 ``BlockPlacement`` (a block's pose in its sub-part's frame).
    state        ``AssemblyState`` (an immutable, canonical graph of blocks whose edges are every
                 pair of engaged blocks; connected components = sub-parts), layouts, JSON.
    actions      ``connect`` / ``disconnect`` (sec. 3.2) and the labels and frame changes that
                 reach a target assembly.
    boxes        ``BlockBoxes``, the top faces of a sub-part as arrays (``boxes_from_layout``)
                 and their ``footprint_centroid_px`` under the overhead camera: what the soft
                 renderer and the test world's painter both draw.
    state_space  ``StateSpace`` (the states seen in training plus the empty state at index 0),
                 the transition model of sec. 5.3.2 and the six ``TARGET_MODELS`` with their
                 building orders.
    residuals    template grids and the residual of eq. 7 (plain and height-layered).
    registration the multi-start search of sec. 5.3.2 (coarse to fine, parallax refinement).
    hypothesis_scores  hypothesis scores of eq. 2 from the registered sub-parts.
    placement    where a hypothesis' sub-parts lie: the Hungarian assignment of sec. 5.3.2
                 without collisions between sub-parts, occluder gains on demand.
    parallax     height layers of multi-level sub-parts moved by their own parallax about the
                 principal point (an opt-in extension of eq. 7).
"""

from jaxpose.assembly.actions import (
    connect,
    disconnect,
    engaging_labels,
    placement_label,
    sub_part_motion,
)
from jaxpose.assembly.blocks import (
    BRICK_HEIGHT_MM,
    FOOTPRINT_CLEARANCE_MM,
    LIBRARY,
    STUD_DIAMETER_MM,
    STUD_HEIGHT_MM,
    STUD_PITCH_MM,
    BlockType,
    block_index,
    check_library,
    library_from_json,
    library_to_json,
)
from jaxpose.assembly.boxes import (
    BlockBoxes,
    boxes_from_layout,
    footprint_centroid_px,
)
from jaxpose.assembly.hypothesis_scores import (
    PARALLAX_DRIFT_PX,
    SIGMA2,
    HypothesisScores,
    score_hypotheses,
)
from jaxpose.assembly.lattice import (
    BlockPlacement,
    EdgeLabel,
)
from jaxpose.assembly.parallax import (
    ParallaxLayers,
    check_layers,
    layer_heights,
    parallax_margin_px,
    parallax_model,
    render_layers,
)
from jaxpose.assembly.placement import (
    COLLISION_SHARE,
    assign,
    best_placement,
    collide,
    placement_values,
)
from jaxpose.assembly.registration import (
    COARSE_TO_FINE_OPTIONS,
    NUM_ROTATIONS,
    PARALLAX_PASSES,
    REFINE_STARTS,
    SOLVER_OPTIONS,
    Registration,
    register,
    registration_starts,
)
from jaxpose.assembly.residuals import (
    GRID_LADDER,
    grid_size_px,
    layered_residuals,
    render_parts,
    template_offsets,
    template_size_px,
    warp_residuals,
)
from jaxpose.assembly.rig import (
    CAMERA_HEIGHT_MM,
    COLOURS,
    FOCAL_PX,
    FPS,
    RIG_INTRINSICS,
    Intrinsics,
)
from jaxpose.assembly.state import (
    EMPTY,
    AssemblyState,
    components,
    edges_with_poses,
    layout,
    state_from_json,
    state_to_json,
)
from jaxpose.assembly.state_space import (
    EMPTY_INDEX,
    TARGET_MODELS,
    StateSpace,
    TargetModel,
    TransitionModel,
    build_actions,
    transition_model,
)

__all__ = [
    "Intrinsics",
    "RIG_INTRINSICS",
    "FOCAL_PX",
    "CAMERA_HEIGHT_MM",
    "FPS",
    "COLOURS",
    "STUD_PITCH_MM",
    "BRICK_HEIGHT_MM",
    "FOOTPRINT_CLEARANCE_MM",
    "STUD_DIAMETER_MM",
    "STUD_HEIGHT_MM",
    "BlockType",
    "LIBRARY",
    "check_library",
    "block_index",
    "library_to_json",
    "library_from_json",
    "EdgeLabel",
    "BlockPlacement",
    "AssemblyState",
    "EMPTY",
    "components",
    "layout",
    "edges_with_poses",
    "state_to_json",
    "state_from_json",
    "connect",
    "disconnect",
    "engaging_labels",
    "placement_label",
    "sub_part_motion",
    "EMPTY_INDEX",
    "StateSpace",
    "TransitionModel",
    "transition_model",
    "TargetModel",
    "TARGET_MODELS",
    "build_actions",
    "BlockBoxes",
    "boxes_from_layout",
    "footprint_centroid_px",
    "COLLISION_SHARE",
    "assign",
    "placement_values",
    "collide",
    "best_placement",
    "ParallaxLayers",
    "layer_heights",
    "parallax_margin_px",
    "render_layers",
    "parallax_model",
    "check_layers",
    "template_size_px",
    "GRID_LADDER",
    "grid_size_px",
    "render_parts",
    "template_offsets",
    "warp_residuals",
    "layered_residuals",
    "NUM_ROTATIONS",
    "REFINE_STARTS",
    "PARALLAX_PASSES",
    "SOLVER_OPTIONS",
    "COARSE_TO_FINE_OPTIONS",
    "registration_starts",
    "Registration",
    "register",
    "SIGMA2",
    "PARALLAX_DRIFT_PX",
    "HypothesisScores",
    "score_hypotheses",
]
