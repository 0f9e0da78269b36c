"""The test world: a z-buffer mesh rasteriser and people/block scenes.

It never reuses the estimators' likelihoods or soft renderer (DESIGN.md, "An honest world";
enforced by the honest-world contract of ``.importlinter``).

Submodules:

    raster, shading  the z-buffer rasteriser, materials, lights and sensor effects.
    rig              camera placement (look-at poses, intrinsics from a field of view, rings).
    people           people scenes from real motion capture (paper 000, 001, 002 inputs).
    block_scene      one frame of paper 003's block world: ``render_state`` of blocks, table
                     and hands under the rig's overhead camera.
    block_scripts    which states a block video shows: ``VideoConfig`` (``CONTROLLED``,
                     ``CHILD``), ``state_sequence``, ``video_plan``.
    blocks           block videos with ground truth: ``build_video``, ``save_video``,
                     ``write_block_videos``.
    top_faces        the exact top-face painter, a reference image of a sub-part.

The block world's public API is re-exported here; the people world is reached through
``jaxpose.synth.people`` (it loads motion capture from the data root).
"""

from jaxpose.synth.block_scene import (
    HAND,
    TABLE,
    HandPose,
    RenderedFrame,
    SensorEffects,
    TablePose,
    block_mesh,
    hand_mesh,
    render_state,
    rig_camera,
    table_mesh,
)
from jaxpose.synth.block_scripts import (
    CHILD,
    CONTROLLED,
    KINDS,
    VideoConfig,
    state_sequence,
    video_plan,
)
from jaxpose.synth.blocks import BlockVideo, build_video, save_video, write_block_videos
from jaxpose.synth.top_faces import draw_top_faces

__all__ = [
    "TABLE",
    "HAND",
    "TablePose",
    "HandPose",
    "SensorEffects",
    "RenderedFrame",
    "rig_camera",
    "block_mesh",
    "table_mesh",
    "hand_mesh",
    "render_state",
    "KINDS",
    "VideoConfig",
    "CONTROLLED",
    "CHILD",
    "state_sequence",
    "video_plan",
    "BlockVideo",
    "build_video",
    "save_video",
    "write_block_videos",
    "draw_top_faces",
]
