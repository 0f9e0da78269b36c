"""Write and execute ``notebooks/core_walkthrough.ipynb`` (run from the repository root).

The notebook's source lives here so that reviews see plain Python; ``python
notebooks/build_core_walkthrough.py`` rebuilds the executed notebook with its figures.
"""

from pathlib import Path

from _builder import Cells

CELLS = [
    (
        "md",
        """# jaxpose core walkthrough

The numerical core shared by the four systems: the conditional Gaussian mixtures of paper 000
(sections 2-3), beam-pruned Viterbi of paper 003 (section 4.2.1) and annealed Metropolis of
paper 002 (section 5). Every step below is a jit-compiled JAX function.""",
    ),
    (
        "code",
        """%matplotlib inline
import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

from jaxpose.core import GMM, gmm, gmm_update, hmm, mcmc

key = jax.random.key(0)""",
    ),
    (
        "md",
        """## 1. A limb conditional p(x_i | x_j) (paper 000 section 2)

A joint mixture over a child state x_i and its parent x_j with partitioned diagonal covariances.
Conditioning on x_j keeps each component's x_i mean and variance and reweights the components by
lambda_k N(x_j; mu_j^k, Lambda_jj^k): the two modes of the child stay linked to the parent's
modes (Fig. 1 (c)-(d) of the paper). The conditional is checked against brute-force Bayes on a
grid.""",
    ),
    (
        "code",
        """joint = GMM.create(weights=jnp.array([0.5, 0.3, 0.2]),
                   means=jnp.array([[-1.0, -1.0], [1.5, 1.0], [0.0, 1.2]]),
                   variances=jnp.array([[0.15, 0.2], [0.1, 0.15], [0.3, 0.1]]))
grid = jnp.linspace(-3, 3, 601)
fig, axes = plt.subplots(1, 2, figsize=(10, 4))
xi, xj = jnp.meshgrid(grid, grid, indexing="ij")
density = jnp.exp(gmm.log_prob(joint, jnp.stack([xi, xj], -1)))
axes[0].contourf(grid, grid, density.T, levels=30)
axes[0].set(xlabel="child x_i", ylabel="parent x_j", title="joint p(x_i, x_j)")
for parent in (-1.0, 0.5, 1.1):
    conditional = gmm.condition(joint, jnp.array([parent]), observed_dims=(1,))
    ours = jnp.exp(gmm.log_prob(conditional, grid[:, None]))
    slice_ = jnp.exp(gmm.log_prob(joint, jnp.stack([grid, jnp.full_like(grid, parent)], -1)))
    brute = slice_ / (slice_.sum() * (grid[1] - grid[0]))
    print(f"x_j = {parent:+.1f}: max |conditional - brute force| = "
          f"{float(jnp.max(jnp.abs(ours - brute))):.2e}")
    axes[1].plot(grid, ours, label=f"x_j = {parent:+.1f}")
    axes[1].plot(grid, brute, "k:", lw=1)
    axes[0].axhline(parent, color="w", lw=0.8)
axes[1].set(xlabel="child x_i", title="p(x_i | x_j) (dotted: brute-force Bayes)")
axes[1].legend();""",
    ),
    (
        "md",
        """## 2. KL-weighted updates focus the mixture (paper 000 eq. 8)

Samples are drawn from the mixture, weighted by an observation likelihood, and each component is
re-estimated from its own samples and blended with weight w = exp(-KL). Components that do not
explain the observation lose weight and are pruned; the mixture converges on the observed mode.
The entropy that allocates particles between parts (eq. 6-7) falls with it.""",
    ),
    (
        "code",
        """prior = GMM.create(weights=jnp.ones(4) / 4,
                   means=jnp.array([[-2.0], [-0.5], [1.0], [2.5]]),
                   variances=jnp.full((4, 1), 0.4))

def likelihood(x):  # an observation that supports x ~ 1.3
    return jnp.exp(-0.5 * ((x[:, 0] - 1.3) / 0.3) ** 2)

@jax.jit
def iterate(model, key):
    samples, component = gmm.sample(model, key, 2000)
    update = gmm_update.kl_update(model, samples, component, likelihood(samples))
    return gmm_update.prune(update.gmm, 0.02)

model, history, entropy = prior, [prior.weights], [gmm.entropy(prior)]
for k in jax.random.split(key, 8):
    model = iterate(model, k)
    history.append(model.weights)
    entropy.append(gmm.entropy(model))
history = np.asarray(history)
fig, axes = plt.subplots(1, 2, figsize=(10, 3.5))
for c in range(history.shape[1]):
    axes[0].plot(history[:, c], marker="o", label=f"component {c}")
axes[0].set(xlabel="iteration", ylabel="weight lambda_k", title="component weights")
axes[0].legend()
axes[1].plot(entropy, marker="o")
axes[1].set(xlabel="iteration", ylabel="nats", title="moment-matched entropy (eqs 6-7)")
print("final active components:", np.flatnonzero(np.asarray(model.mask)),
      "means:", np.round(np.asarray(model.means[:, 0]), 2))""",
    ),
    (
        "md",
        """## 3. Beam-pruned Viterbi (paper 003 eq. 6)

Every state whose best prefix score falls below G times the best is dropped. On a sparse,
confident HMM, large G visits a small fraction of the (t, state) pairs and still returns the exact
path; G = 0 is exact Viterbi.""",
    ),
    (
        "code",
        """rng = np.random.default_rng(0)
S, T = 60, 300
A = np.where(rng.random((S, S)) < 0.08, rng.random((S, S)), 0.0) + np.eye(S)
A /= A.sum(1, keepdims=True)
truth = [0]
for _ in range(T - 1):
    truth.append(rng.choice(S, p=A[truth[-1]]))
log_lik = np.log(np.full((T, S), 0.02))
log_lik[np.arange(T), truth] = np.log(0.6)
log_lik += 0.5 * rng.normal(size=(T, S))
with np.errstate(divide="ignore"):  # log 0 = -inf marks impossible moves
    log_A, log_pi = np.log(A), np.log(np.eye(S)[0])
exact = hmm.max_sum(log_pi, log_A, log_lik)
rows = []
for G in (0.0, 1e-8, 1e-4, 1e-2, 0.1, 0.5):
    d = hmm.max_sum(log_pi, log_A, log_lik, prune=G)
    rows.append((G, float(d.visited_fraction), bool(np.all(d.path == exact.path))))
    print(f"G = {G:<6g} visited {float(d.visited_fraction):6.1%}  exact path: {rows[-1][2]}")
plt.figure(figsize=(5, 3.5))
plt.semilogx([max(r[0], 1e-10) for r in rows], [r[1] for r in rows], marker="o")
plt.xlabel("pruning coefficient G (0 drawn at 1e-10)")
plt.ylabel("fraction of states visited");""",
    ),
    (
        "md",
        """## 4. Annealed Metropolis finds the global mode (paper 002 section 5)

A random-walk Metropolis chain on p(x)^(1/T_i) with a decreasing temperature schedule, 64 chains
at once with vmap, started in a corner of a Rastrigin-like landscape; the best state seen is the
MAP estimate.""",
    ),
    (
        "code",
        """def log_density(x):
    return -(20 + jnp.sum(x**2 - 10 * jnp.cos(2 * jnp.pi * x))) / 2

sampler = mcmc.metropolis(log_density, mcmc.random_walk(0.3))
temperatures = jnp.geomspace(20.0, 0.05, 3000)
keys = jax.random.split(jax.random.key(1), 64)
starts = jnp.full((64, 2), 4.0)
run = jax.jit(jax.vmap(lambda k, x: mcmc.anneal(k, sampler.step, sampler.init(x), temperatures,
                                                thin=10)))
result = run(keys, starts)
best = int(jnp.argmax(result.best_log_density))
print("best state:", np.round(np.asarray(result.best_position[best]), 3),
      "log density:", float(result.best_log_density[best]))
grid = jnp.linspace(-5, 5, 200)
gx, gy = jnp.meshgrid(grid, grid)
plt.figure(figsize=(5, 4.5))
plt.contourf(grid, grid, jax.vmap(jax.vmap(log_density))(jnp.stack([gx, gy], -1)), levels=30)
for c in range(4):
    trace = np.asarray(result.positions[c])
    plt.plot(trace[:, 0], trace[:, 1], lw=0.7)
plt.plot(*np.asarray(result.best_position[best]), "w*", ms=12)
plt.title("annealed chains (4 of 64) and the best state");""",
    ),
]


NOTEBOOK = Path(__file__).with_name("core_walkthrough.ipynb")


if __name__ == "__main__":
    NB = Cells()
    NB.cells = CELLS
    NB.build(NOTEBOOK, timeout=600)
