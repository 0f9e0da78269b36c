"""Core numerics of jaxpose: geometry, Gaussian mixtures, PCA and the inference engines.

Submodules (functions with generic names such as ``gmm.sample`` stay in their module's
namespace; the main types and entry points are re-exported here):

    rotations        quaternions, rotation vectors and Euler angles.
    rigid            SE(2) and SE(3) rigid motions as flat parameter vectors.
    cameras          orthographic and perspective cameras, back-projected rays.
    vectors          floored normalisation of vectors (numpy or JAX).
    gmm              diagonal-covariance Gaussian mixtures with static-shape component masks:
                     densities, sampling, conditioning, moment matching, entropy, KL
                     (paper 000 secs 2-3).
    gmm_update       re-estimation from tagged samples, the KL-weighted update (paper 000
                     eq. 8) and pruning.
    gmm_fit          weighted EM with k-means++ initialisation, batched with vmap.
    pca              principal component analysis and the ridge map of paper 002 eq. 1.
    hmm              Viterbi max-sum with beam pruning and two schedules (paper 003 sec. 4.2).
    hmm_transitions  sparse transitions and transition estimation (paper 003 sec. 5.3.2).
    mcmc             Metropolis-Hastings, block updates and simulated annealing (paper 002
                     sec 5).
    lsq              batched multi-start least squares on optimistix with box bounds and early
                     exit (paper 003 eq. 7, paper 002 eq. 7).
"""

from jaxpose.core import (
    cameras,
    gmm,
    gmm_fit,
    gmm_update,
    hmm,
    hmm_transitions,
    lsq,
    mcmc,
    pca,
    rigid,
    rotations,
    vectors,
)
from jaxpose.core.cameras import OrthographicCamera, PerspectiveCamera
from jaxpose.core.gmm import GMM
from jaxpose.core.gmm_fit import fit_em
from jaxpose.core.hmm import Decoding, max_sum
from jaxpose.core.hmm_transitions import SparseTransitions, estimate_transitions
from jaxpose.core.lsq import MultiStartResult, multistart_least_squares
from jaxpose.core.mcmc import anneal, metropolis
from jaxpose.core.pca import PCA, fit_pca, ridge_map
from jaxpose.core.rigid import SE2, SE3

__all__ = [
    "rotations",
    "rigid",
    "cameras",
    "vectors",
    "gmm",
    "gmm_update",
    "gmm_fit",
    "hmm",
    "hmm_transitions",
    "lsq",
    "mcmc",
    "pca",
    "SE2",
    "SE3",
    "OrthographicCamera",
    "PerspectiveCamera",
    "GMM",
    "fit_em",
    "Decoding",
    "SparseTransitions",
    "estimate_transitions",
    "max_sum",
    "MultiStartResult",
    "multistart_least_squares",
    "anneal",
    "metropolis",
    "PCA",
    "fit_pca",
    "ridge_map",
]
