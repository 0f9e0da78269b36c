"""Low-level numeric kernels shared by the layers of jaxpose, installed as ``jaxpose.kernels``.

Pure JAX implementations of the innermost loops; they import nothing from the layers above
(only the boundary checks of ``jaxpose._checks``).

    maxplus   max-plus vector-matrix and matrix-matrix products (dense and sparse), the
              argmax used by Viterbi back-tracking (jaxpose.core.hmm) and a fast first-argmax.
    bilinear  differentiable bilinear image sampling with a validity mask (registration).
"""

from jaxpose.kernels.bilinear import bilinear_sample
from jaxpose.kernels.maxplus import (
    first_argmax,
    maxplus_argmax,
    maxplus_matmul,
    maxplus_vecmat,
    maxplus_vecmat_sparse,
)

__all__ = [
    "bilinear_sample",
    "first_argmax",
    "maxplus_argmax",
    "maxplus_matmul",
    "maxplus_vecmat",
    "maxplus_vecmat_sparse",
]
