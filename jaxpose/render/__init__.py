"""Differentiable soft renders used by the estimators (and nothing else; DESIGN.md "Layers").

Submodules:

    templates    soft RGB, depth and alpha templates of a block sub-part seen by the overhead
                 camera of paper 003 (sec. 4.1.1): top faces (arrays) as sigmoid-edged
                 rectangles, composited by height; ``Template``, ``render_template``.

Renders take arrays and camera numbers only: the faces of a sub-part are built from assembly
objects by :mod:`jaxpose.assembly.boxes`. The test world (``jaxpose.synth``) never uses these
renders: it rasterises meshes with a z-buffer, so that estimators are not scored against their
own model.
"""

from jaxpose.render.templates import Template, render_template

__all__ = ["Template", "render_template"]
