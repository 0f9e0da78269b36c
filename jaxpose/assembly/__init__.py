"""Assembly representation of paper 003 (sec. 3): DUPLO blocks, state graphs, actions, state spaces.

Submodules:

    rig          facts of paper 003's capture rig in one place: ``RIG_INTRINSICS``
                 (``Intrinsics``), ``FOCAL_PX``, ``CAMERA_HEIGHT_MM``, ``FPS``, block ``COLOURS``;
                 read by the estimators and the test world alike.
    blocks       ``BlockType`` (stud counts, colour, sizes in mm, stud positions), the block
                 ``LIBRARY`` of the test world (2x2 and 2x4 bricks in the four saturated colours
                 of sec. 5.3.1) and the on-disk block-library file.
    state        ``EdgeLabel`` (a relative pose on the stud lattice, to and from ``SE3``),
                 ``AssemblyState`` (an immutable, canonical graph of blocks whose edges are every
                 pair of engaged blocks; connected components = sub-parts), the actions
                 ``connect`` / ``disconnect``, layouts for rendering, JSON.
    boxes        ``BlockBoxes``, the top faces of a sub-part as arrays (``boxes_from_layout``)
                 and their ``footprint_centroid_px`` under the overhead camera: what the soft
                 renderer and the test world's painter both draw.
    state_space  ``StateSpace`` (the states seen in training plus the empty state at index 0),
                 the transition model of sec. 5.3.2 and the six ``TARGET_MODELS`` with their
                 building orders.
    registration template registration (eq. 7, sec. 5.3.2) and hypothesis scores (eq. 2).
    placement    where a hypothesis' sub-parts lie: the Hungarian assignment of sec. 5.3.2
                 without collisions between sub-parts, occluder gains on demand.
    parallax     height layers of multi-level sub-parts moved by their own parallax about the
                 principal point (an opt-in extension of eq. 7).
"""
