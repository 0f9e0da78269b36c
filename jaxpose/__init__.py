"""jaxpose: JAX-accelerated, differentiable model-based pose, shape and assembly estimation.

Layers (imports point downward only, see DESIGN.md): ``jaxpose.methods`` (the four systems)
stand on ``body``, ``assembly``, ``vision`` and ``render``, which stand on ``jaxpose.core``
(geometry, GMMs, PCA, inference engines) and ``jaxpose.kernels``.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("jaxpose")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
