"""Low-level numeric kernels shared by the layers of jaxpose, installed as ``jaxpose.kernels``.

Pure JAX implementations (with optional Pallas variants) of the innermost loops: the max-plus
step of Viterbi, soft rasterisation, histogram binning, bilinear sampling and distance
transforms. Each kernel lands with the issue that first needs it.
"""

__all__: list[str] = []
