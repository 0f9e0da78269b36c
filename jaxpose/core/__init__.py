"""Core numerics of jaxpose: geometry, Gaussian mixtures, PCA and the inference engines.

Submodules (functions with generic names such as ``gmm.sample`` stay in their module's
namespace; the main types and entry points are re-exported here):

    geometry  quaternions, Euler angles, SE(2)/SE(3), orthographic and perspective cameras.
    gmm       diagonal-covariance Gaussian mixtures with static-shape component masks:
              conditioning, moment matching, KL, the KL-weighted update (paper 000 secs 2-3).
    gmm_fit   weighted EM with k-means++ initialisation, batched with vmap.
    pca       principal component analysis and the ridge map of paper 002 eq. 1.
    hmm       Viterbi max-sum with beam pruning, sparse transitions, two schedules and
              transition estimation (paper 003 secs 4.2, 5.3.2).
    mcmc      Metropolis-Hastings, block updates and simulated annealing (paper 002 sec 5).
    lsq       batched multi-start least squares on optimistix with box bounds and early exit
              (paper 003 eq. 7, paper 002 eq. 7).
"""

from jaxpose.core import geometry, gmm, gmm_fit, hmm, lsq, mcmc, pca
from jaxpose.core.geometry import SE2, SE3, OrthographicCamera, PerspectiveCamera
from jaxpose.core.gmm import GMM
from jaxpose.core.gmm_fit import fit_em
from jaxpose.core.hmm import Decoding, SparseTransitions, estimate_transitions, max_sum
from jaxpose.core.lsq import MultiStartResult, multistart_least_squares
from jaxpose.core.mcmc import anneal, metropolis
from jaxpose.core.pca import PCA, fit_pca, ridge_map

__all__ = [
    "geometry", "gmm", "gmm_fit", "hmm", "lsq", "mcmc", "pca",
    "SE2", "SE3", "OrthographicCamera", "PerspectiveCamera",
    "GMM", "fit_em",
    "Decoding", "SparseTransitions", "estimate_transitions", "max_sum",
    "MultiStartResult", "multistart_least_squares",
    "anneal", "metropolis",
    "PCA", "fit_pca", "ridge_map",
]
