"""jaxpose.core.lsq against scipy.optimize.least_squares (float64), brute force and FD."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import least_squares, lsq_linear

from jaxpose.core.lsq import (
    CONVERGED,
    DOMINATED,
    EarlyExit,
    multistart_least_squares,
)

TIGHT = {"xtol": 1e-14, "ftol": 1e-14, "gtol": 1e-14}


# ---- problem catalogue ---------------------------------------------------------------------
def rosenbrock(x, args):
    return jnp.stack([10 * (x[1] - x[0] ** 2), 1 - x[0]])


def decay(p, data):
    t, y = data
    return p[0] * jnp.exp(-p[1] * t) + p[2] - y


def decay_np(p, t, y):
    return p[0] * np.exp(-p[1] * t) + p[2] - y


def gaussian(p, data):
    t, y = data
    return p[0] * jnp.exp(-0.5 * ((t - p[1]) / p[2]) ** 2) - y


LINKS = np.array([1.0, 0.8, 0.6])
JOINT_LO = np.array([-1.5, -2.0, -2.0])
JOINT_HI = np.array([1.5, 2.0, 2.0])
ARM_STARTS = np.array([[0.0, 0.5, 0.5], [0.0, -0.5, -0.5], [1.0, -1.0, 1.0], [-1.0, 1.0, -1.0]])


def arm(theta, target, lib=jnp):
    phi = lib.cumsum(theta)
    return lib.stack([lib.sum(LINKS * lib.cos(phi)), lib.sum(LINKS * lib.sin(phi))]) - target


def _decay_data(seed=0, n=40, true=(2.0, 1.3, 0.5), noise=0.02):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 4, n)
    return t, decay_np(np.array(true), t, 0) + noise * rng.standard_normal(n)


def _f32(*arrays):
    return tuple(jnp.asarray(a, jnp.float32) for a in arrays)


DECAY_STARTS = np.array([[1.0, 0.5, 0.0], [3.0, 2.0, 1.0], [0.5, 0.1, -1.0]])


# ---- unbounded problems vs scipy -----------------------------------------------------------
def test_rosenbrock():
    res = multistart_least_squares(rosenbrock, np.array([[-1.2, 1.0], [2.0, -1.0]]))
    ref = least_squares(lambda x: [10 * (x[1] - x[0] ** 2), 1 - x[0]], [-1.2, 1.0], **TIGHT)
    np.testing.assert_allclose(res.best_value, ref.x, atol=1e-4)
    assert float(res.best_cost) < 1e-9 and res.value.shape == (2, 2)
    assert bool(res.success[res.best_index])


def test_exponential_decay_fit_with_noise():
    t, y = _decay_data()
    res = multistart_least_squares(decay, DECAY_STARTS, _f32(t, y))
    ref = least_squares(decay_np, DECAY_STARTS[0], args=(t, y), **TIGHT)
    np.testing.assert_allclose(res.best_value, ref.x, rtol=2e-4, atol=2e-4)
    np.testing.assert_allclose(res.best_cost, ref.cost, rtol=1e-4)
    # cost convention: 0.5 * sum(r^2), evaluated at each start's value
    r = jax.vmap(decay, in_axes=(0, None))(res.value, _f32(t, y))
    np.testing.assert_allclose(res.cost, 0.5 * jnp.sum(r**2, axis=1), rtol=1e-5)


@pytest.mark.parametrize("solver", ["gauss_newton", "dogleg"])
def test_other_solvers_agree(solver):
    t, y = _decay_data()
    ref = least_squares(decay_np, DECAY_STARTS[0], args=(t, y), **TIGHT)
    res = multistart_least_squares(decay, DECAY_STARTS[:1], _f32(t, y), solver=solver)
    np.testing.assert_allclose(res.best_value, ref.x, rtol=2e-4, atol=2e-4)


def test_gaussian_fit_cholesky_linear_solver():
    rng = np.random.default_rng(1)
    t = np.linspace(-3, 5, 60)
    y = 1.5 * np.exp(-0.5 * ((t - 1.2) / 0.8) ** 2) + 0.03 * rng.standard_normal(60)
    starts = np.array([[1.0, 0.0, 1.0], [2.0, 2.0, 1.5]])
    res = multistart_least_squares(gaussian, starts, _f32(t, y), linear_solver="cholesky")
    ref = least_squares(
        lambda p: p[0] * np.exp(-0.5 * ((t - p[1]) / p[2]) ** 2) - y, starts[0], **TIGHT
    )
    np.testing.assert_allclose(np.abs(res.best_value), np.abs(ref.x), rtol=2e-4, atol=2e-4)
    np.testing.assert_allclose(res.best_cost, ref.cost, rtol=1e-4)


# ---- bounds (paper 002 eq. 7) --------------------------------------------------------------
def test_bounded_solution_on_a_bound():
    t, y = _decay_data()
    lower, upper = np.array([0.0, 0.0, -5.0]), np.array([10.0, 1.0, 5.0])  # true rate 1.3 > 1
    starts = np.array([[1.0, 0.5, 0.0], [3.0, 0.9, 1.0]])
    res = multistart_least_squares(decay, starts, _f32(t, y), lower=lower, upper=upper)
    ref = least_squares(decay_np, starts[0], args=(t, y), bounds=(lower, upper), **TIGHT)
    assert float(res.best_value[1]) == 1.0 and ref.x[1] == pytest.approx(1.0)
    np.testing.assert_allclose(res.best_value, ref.x, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(res.best_cost, ref.cost, rtol=1e-5)


def test_bounded_solution_strictly_inside_and_one_sided():
    t, y = _decay_data()
    lower, upper = np.array([0.0, 0.0, -np.inf]), np.array([np.inf, 3.0, 2.0])
    res = multistart_least_squares(decay, DECAY_STARTS[:2], _f32(t, y), lower=lower, upper=upper)
    ref = least_squares(decay_np, DECAY_STARTS[0], args=(t, y), **TIGHT)  # unconstrained
    assert np.all(ref.x > lower) and np.all(ref.x < upper)
    np.testing.assert_allclose(res.best_value, ref.x, rtol=2e-4, atol=2e-4)


def test_bounded_start_on_the_active_bound():
    t, y = _decay_data()
    lower, upper = np.array([0.0, 0.0, -5.0]), np.array([10.0, 1.0, 5.0])
    starts = np.array([[1.0, 1.0, 0.0], [10.0, 0.0, -5.0]])  # on the active bound; a corner
    res = multistart_least_squares(decay, starts, _f32(t, y), lower=lower, upper=upper)
    ref = least_squares(decay_np, [1.0, 0.5, 0.0], args=(t, y), bounds=(lower, upper), **TIGHT)
    assert float(res.value[0, 1]) == 1.0
    np.testing.assert_allclose(res.value[0], ref.x, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(res.cost[0], ref.cost, rtol=1e-5)


def linear(theta, data):
    a, b = data
    return a @ theta - b


@pytest.mark.parametrize("num_params", [8, 20])  # unrolled Cholesky; LAPACK above 16
def test_bounded_linear_least_squares_matches_lsq_linear(num_params):
    rng = np.random.default_rng(num_params)
    a, b = rng.standard_normal((30, num_params)), 2 * rng.standard_normal(30)
    lower, upper = np.full(num_params, -0.3), np.full(num_params, 0.3)
    ref = lsq_linear(a, b, bounds=(lower, upper), tol=1e-12)
    res = multistart_least_squares(
        linear, np.zeros((1, num_params)), _f32(a, b), lower=lower, upper=upper
    )
    active = np.isclose(ref.x, lower) | np.isclose(ref.x, upper)
    assert 0 < active.sum() < num_params
    value = np.asarray(res.best_value)
    np.testing.assert_array_equal(value[active], ref.x[active].astype(np.float32))
    np.testing.assert_allclose(value, ref.x, atol=1e-5)
    np.testing.assert_allclose(res.best_cost, ref.cost, rtol=1e-5)
    assert bool(res.success[0])


def _arm_scipy(target):
    sols = [
        least_squares(arm, s, args=(target, np), bounds=(JOINT_LO, JOINT_HI), **TIGHT)
        for s in ARM_STARTS
    ]
    return min(sols, key=lambda r: r.cost)


# (-2.63, 0.11): far behind the base; a long Gauss-Newton step from the first start, projected
# onto the box, lands on a corner that is a spurious constrained minimum.
@pytest.mark.parametrize("target", [(1.2, 1.4), (-0.4, 1.1), (-2.5, -1.2), (-2.63, 0.11)])
def test_three_link_planar_ik_with_joint_limits(target):
    target = np.array(target)
    res = multistart_least_squares(
        arm,
        ARM_STARTS,
        jnp.asarray(target, jnp.float32),
        lower=JOINT_LO,
        upper=JOINT_HI,
        rtol=1e-6,
        atol=1e-7,
    )
    ref = _arm_scipy(target)
    value = np.asarray(res.best_value)
    assert np.all(value >= JOINT_LO) and np.all(value <= JOINT_HI)
    if ref.cost < 1e-20:  # reachable: residual at float32 precision
        assert np.linalg.norm(arm(value.astype(np.float64), target, np)) < 1e-6
    else:  # unreachable: pulled onto the limits, same as scipy
        np.testing.assert_allclose(res.best_cost, ref.cost, rtol=1e-4)
        np.testing.assert_allclose(value, ref.x, atol=1e-3)
        active = np.isclose(ref.x, JOINT_LO) | np.isclose(ref.x, JOINT_HI)
        assert active.any()
        np.testing.assert_array_equal(value[active], ref.x[active].astype(np.float32))


# ---- multi-start, batching, early exit, compilation ----------------------------------------
def wiggle(theta, args):
    return jnp.stack([2.0 * jnp.sin(2.0 * theta[0]), theta[0] - 2.5])


def test_multistart_finds_the_global_minimum():
    grid = np.linspace(-6, 6, 200001)
    brute = grid[np.argmin(4 * np.sin(2 * grid) ** 2 + (grid - 2.5) ** 2)]
    starts = np.linspace(-6, 6, 13)[:, None]
    res = multistart_least_squares(wiggle, starts)
    np.testing.assert_allclose(res.best_value[0], brute, atol=1e-4)
    assert float(jnp.max(res.cost)) > float(res.best_cost) + 1.0  # real local minima exist
    local = least_squares(lambda x: [2 * np.sin(2 * x[0]), x[0] - 2.5], [-6.0], **TIGHT)
    assert local.cost > float(res.best_cost) + 1.0  # a single start can fail


def test_vmap_over_problems_equals_loop():
    datasets = [_decay_data(seed) for seed in range(3)]
    ts = jnp.stack([jnp.asarray(d[0], jnp.float32) for d in datasets])
    ys = jnp.stack([jnp.asarray(d[1], jnp.float32) for d in datasets])
    batched = jax.vmap(lambda t, y: multistart_least_squares(decay, DECAY_STARTS, (t, y)))(ts, ys)
    for i in range(3):
        single = multistart_least_squares(decay, DECAY_STARTS, (ts[i], ys[i]))
        np.testing.assert_allclose(batched.best_value[i], single.best_value, rtol=1e-5, atol=1e-5)
        np.testing.assert_array_equal(batched.best_index[i], single.best_index)


def test_early_exit_keeps_the_best_solution_and_saves_steps():
    starts = np.linspace(-6, 6, 13)[:, None]
    fast = multistart_least_squares(wiggle, starts, early_exit=EarlyExit(patience=5))
    full = multistart_least_squares(wiggle, starts, early_exit=None)
    np.testing.assert_allclose(fast.best_value, full.best_value, atol=1e-5)
    np.testing.assert_allclose(fast.best_cost, full.best_cost, rtol=1e-5)
    assert int(fast.num_steps.max()) <= int(full.num_steps.max())
    statuses = set(np.asarray(fast.status).tolist())
    assert statuses <= {CONVERGED, DOMINATED}


def test_rule3_without_waiting_for_the_best_start():
    """``wait_for_best=False``: dominated starts stop before the best start has converged, the
    best solution is unchanged, and each of them is above (1 + margin) x the final best cost
    (the running best only falls); lanes still change no start's results."""
    starts = np.linspace(-6, 6, 13)[:, None]
    rule = EarlyExit(patience=5, min_steps=3, margin=0.1, wait_for_best=False)
    eager = multistart_least_squares(wiggle, starts, early_exit=rule)
    waiting = multistart_least_squares(wiggle, starts, early_exit=rule._replace(wait_for_best=True))
    full = multistart_least_squares(wiggle, starts, early_exit=None)
    np.testing.assert_allclose(eager.best_value, full.best_value, atol=1e-5)
    np.testing.assert_allclose(eager.best_cost, full.best_cost, rtol=1e-5)
    steps, status = np.asarray(eager.num_steps), np.asarray(eager.status)
    dominated = status == DOMINATED
    assert dominated.any()
    assert np.all(np.asarray(eager.cost)[dominated] > 1.1 * float(eager.best_cost))
    assert steps[dominated].min() < steps[int(eager.best_index)]  # stopped before the best did
    assert steps.sum() < np.asarray(waiting.num_steps).sum()
    gathered = multistart_least_squares(wiggle, starts, early_exit=rule, lanes=(8, 4, 2, 1))
    for field in ("value", "cost", "num_steps", "status", "best_index"):
        np.testing.assert_array_equal(getattr(gathered, field), getattr(eager, field))


@pytest.mark.parametrize("bounded", [False, True])
@pytest.mark.parametrize("lanes", [1, (8, 4, 2, 1), (12, 3)])
def test_lanes_give_the_same_per_start_results(lanes, bounded):
    """Gathering the last running starts into smaller batches changes no start's path: values,
    costs, steps and statuses equal the ungathered loop's, dominated starts (rule 3, whose best
    may sit outside the gathered rows) included."""
    starts = np.linspace(-6, 6, 13)[:, None]
    box = {"lower": -7.0, "upper": 7.0} if bounded else {}
    plain = multistart_least_squares(wiggle, starts, **box)
    gathered = multistart_least_squares(wiggle, starts, lanes=lanes, **box)
    steps = np.asarray(plain.num_steps)
    assert steps.max() > np.median(steps) > steps.min()  # a tail for the lanes to run
    assert DOMINATED in set(np.asarray(plain.status).tolist())
    for field in ("value", "cost", "num_steps", "status", "best_index"):
        np.testing.assert_array_equal(getattr(gathered, field), getattr(plain, field))


def test_lanes_under_vmap_over_problems():
    datasets = [_decay_data(seed) for seed in range(3)]
    ts = jnp.stack([jnp.asarray(d[0], jnp.float32) for d in datasets])
    ys = jnp.stack([jnp.asarray(d[1], jnp.float32) for d in datasets])

    def solve(t, y, lanes):
        return multistart_least_squares(decay, DECAY_STARTS, (t, y), lanes=lanes)

    plain = jax.vmap(lambda t, y: solve(t, y, ()))(ts, ys)
    gathered = jax.vmap(lambda t, y: solve(t, y, (2, 1)))(ts, ys)
    np.testing.assert_array_equal(gathered.value, plain.value)
    np.testing.assert_array_equal(gathered.num_steps, plain.num_steps)


def test_no_retrace_for_new_data_of_the_same_shape():
    traces = []

    def counted(p, data):
        traces.append(1)
        return decay(p, data)

    t, y = _decay_data(0)
    multistart_least_squares(counted, DECAY_STARTS, _f32(t, y))
    first = len(traces)
    t2, y2 = _decay_data(5)
    multistart_least_squares(counted, DECAY_STARTS + 0.1, _f32(t2, y2))
    assert len(traces) == first


# ---- implicit-adjoint gradients ------------------------------------------------------------
@pytest.mark.slow
def test_gradient_through_the_solution_matches_scipy_finite_differences():
    t, y = _decay_data()

    def best(scale):
        data = (jnp.asarray(t, jnp.float32), scale * jnp.asarray(y, jnp.float32))
        res = multistart_least_squares(decay, DECAY_STARTS, data)
        return res.best_value, res.best_cost

    jac, grad_cost = jax.jacfwd(best)(1.0)  # forward mode; the bounded test uses reverse
    h = 1e-4
    sols = [
        least_squares(decay_np, DECAY_STARTS[0], args=(t, s * y), **TIGHT) for s in (1 + h, 1 - h)
    ]
    fd = (sols[0].x - sols[1].x) / (2 * h)
    np.testing.assert_allclose(jac, fd, rtol=2e-3, atol=2e-3)
    np.testing.assert_allclose(grad_cost, (sols[0].cost - sols[1].cost) / (2 * h), rtol=2e-3)


def test_bounded_gradient_zero_on_active_bound():
    t, y = _decay_data()
    lower, upper = np.array([0.0, 0.0, -5.0]), np.array([10.0, 1.0, 5.0])
    starts = np.array([[1.0, 0.5, 0.0], [3.0, 0.9, 1.0]])

    def best(scale):
        data = (jnp.asarray(t, jnp.float32), scale * jnp.asarray(y, jnp.float32))
        return multistart_least_squares(decay, starts, data, lower=lower, upper=upper).best_value

    jac = jax.jacrev(best)(1.0)
    h = 1e-4
    sols = [
        least_squares(decay_np, starts[0], args=(t, s * y), bounds=(lower, upper), **TIGHT)
        for s in (1 + h, 1 - h)
    ]
    fd = (sols[0].x - sols[1].x) / (2 * h)
    assert float(jac[1]) == 0.0
    np.testing.assert_allclose(jac, fd, rtol=2e-3, atol=2e-3)


# ---- bad input -----------------------------------------------------------------------------
def nan_residual(p, args):
    return jnp.stack([jnp.log(p[0]), p[1]])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"starts": np.zeros(3)}, "starts"),
        ({"starts": np.array([[np.nan, 1.0, 0.0]])}, "starts"),
        ({"solver": "bfgs"}, "solver"),
        ({"linear_solver": "lu"}, "linear_solver"),
        ({"rtol": 0.0}, "rtol"),
        ({"atol": -1.0}, "atol"),
        ({"max_steps": 0}, "max_steps"),
        ({"lower": np.zeros(3)}, "lower, upper"),
        ({"lower": np.ones(3), "upper": np.zeros(3)}, "lower < upper"),
        ({"lower": np.zeros(2), "upper": np.ones(2)}, "lower"),
        ({"lower": np.full(3, 2.0), "upper": np.full(3, 5.0)}, "starts: rows"),
        ({"lower": np.full(3, np.nan), "upper": np.ones(3)}, "lower"),
        ({"lower": np.full(3, -9.0), "upper": np.full(3, 9.0), "solver": "dogleg"}, "solver"),
        ({"early_exit": EarlyExit(patience=0)}, "patience"),
        ({"early_exit": EarlyExit(margin=-1.0)}, "margin"),
        ({"early_exit": EarlyExit(wait_for_best=1)}, "wait_for_best"),
        ({"lanes": 0}, "lanes"),
        ({"lanes": (2, 4)}, "decreasing"),
        ({"residual_fn": "decay"}, "residual_fn"),
        ({"residual_fn": nan_residual, "starts": np.array([[-1.0, 0.0]])}, "residual_fn"),
    ],
)
def test_bad_input(kwargs, match):
    t, y = _decay_data()
    call = {"residual_fn": decay, "starts": DECAY_STARTS[:1], "args": _f32(t, y), **kwargs}
    with pytest.raises(ValueError, match=match):
        multistart_least_squares(
            call.pop("residual_fn"), call.pop("starts"), call.pop("args"), **call
        )
