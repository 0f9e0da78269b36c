"""Core numerics of jaxpose: geometry, Gaussian mixtures, PCA and the inference engines.

Submodules:
    geometry  quaternions, Euler angles, SE(2)/SE(3), orthographic and perspective cameras.
    gmm       diagonal-covariance Gaussian mixtures with static-shape component masks
              (paper 000 sections 2-3).
    pca       principal component analysis and the ridge map of paper 002 eq. 1.
"""
