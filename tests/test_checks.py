"""Boundary validation: named errors on bad input, value checks skipped under tracing."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxpose._checks import (
    check_array,
    check_choice,
    check_int,
    check_key,
    check_positive,
    check_probability,
)


def test_named_dims_bind_across_arguments():
    dims = {}
    check_array("means", np.zeros((3, 2)), ("K", "D"), dims=dims)
    check_array("variances", np.ones((3, 2)), ("K", "D"), dims=dims)
    assert dims == {"K": 3, "D": 2}
    with pytest.raises(ValueError, match=r"variances: expected shape \(K, D\)"):
        check_array("variances", np.ones((3, 4)), ("K", "D"), dims=dims)


def test_leading_batch_dims_and_exact_sizes():
    assert check_array("q", np.zeros((5, 7, 4)), (..., 4)).shape == (5, 7, 4)
    with pytest.raises(ValueError, match=r"q: expected shape \(\.\.\., 4\), got \(5, 3\)"):
        check_array("q", np.zeros((5, 3)), (..., 4))
    with pytest.raises(ValueError, match="got \\(2,\\)"):
        check_array("x", np.zeros(2), (None, None))


def test_nan_empty_dtype_and_ragged():
    with pytest.raises(ValueError, match="x: contains NaN"):
        check_array("x", np.array([1.0, np.nan]))
    with pytest.raises(ValueError, match="x: expected a non-empty array"):
        check_array("x", np.zeros((0, 3)))
    with pytest.raises(ValueError, match="idx: expected an integer array"):
        check_array("idx", np.zeros(3), dtype="int")
    with pytest.raises(ValueError, match="x: expected"):
        check_array("x", [[1.0, 2.0], [3.0]])
    with pytest.raises(ValueError, match="x: expected an array"):
        check_array("x", "abc")


def test_ints_become_default_float():
    out = check_array("x", np.arange(3))
    assert out.dtype == jnp.float32


def test_value_checks_skipped_under_jit_shape_checks_kept():
    @jax.jit
    def f(x):
        return check_array("x", x, (3,)).sum()

    assert np.isnan(float(f(jnp.array([1.0, jnp.nan, 2.0]))))
    with pytest.raises(ValueError, match="x: expected shape"):
        f(jnp.zeros(4))


def test_scalars_keys_and_choices():
    with pytest.raises(ValueError, match="sigma: expected a positive number"):
        check_positive("sigma", 0.0)
    with pytest.raises(ValueError, match="keep: expected a number in"):
        check_probability("keep", 1.5)
    with pytest.raises(ValueError, match="n: expected an integer >= 1"):
        check_int("n", 0, minimum=1)
    with pytest.raises(ValueError, match="n: expected an integer"):
        check_int("n", 2.5)
    with pytest.raises(ValueError, match="variant: expected one of"):
        check_choice("variant", "x", ("a", "b"))
    check_key("key", jax.random.key(0))
    check_key("key", jax.random.PRNGKey(0))
    with pytest.raises(ValueError, match="key: expected a jax.random key"):
        check_key("key", 0)


def test_concrete_constants_inside_a_trace_are_still_checked():
    bad = np.array([1.0, np.nan])

    def f(x):
        check_array("constant", bad)
        return x

    with pytest.raises(ValueError, match="constant: contains NaN"):
        jax.jit(f)(1.0)
    with pytest.raises(ValueError, match="constant: contains NaN"):
        jax.eval_shape(f, 1.0)


def test_positive_and_nonnegative_arrays():
    check_array("variances", np.ones(3), positive=True)
    with pytest.raises(ValueError, match="variances: expected positive values, got min 0"):
        check_array("variances", np.array([1.0, 0.0]), positive=True)
    check_array("weights", np.array([0.0, 1.0]), nonnegative=True)
    with pytest.raises(ValueError, match="weights: expected non-negative values"):
        check_array("weights", np.array([-1.0, 1.0]), nonnegative=True)


def test_check_rng():
    from jaxpose._checks import check_rng

    generator = np.random.default_rng(3)
    assert check_rng("rng", generator) is generator
    assert check_rng("rng", 3).integers(1 << 30) == np.random.default_rng(3).integers(1 << 30)
    for bad in (-1, 1.5, "seed"):
        with pytest.raises(ValueError, match="rng"):
            check_rng("rng", bad)


def test_atomic_savez(tmp_path, monkeypatch):
    from jaxpose import _atomic

    path = _atomic.atomic_savez(tmp_path / "a.npz", {"x": np.arange(3)})
    np.testing.assert_array_equal(np.load(path)["x"], np.arange(3))
    monkeypatch.setattr(
        _atomic.np, "savez_compressed", lambda *a, **k: (_ for _ in ()).throw(OSError)
    )
    with pytest.raises(OSError):
        _atomic.atomic_savez(tmp_path / "a.npz", {"x": np.zeros(2)})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.npz"]
    np.testing.assert_array_equal(np.load(path)["x"], np.arange(3))


def test_staged_folder(tmp_path):
    from jaxpose import _atomic

    with _atomic.staged_folder(tmp_path / "done") as staging:
        (staging / "a.txt").write_text("x")
    assert (tmp_path / "done" / "a.txt").read_text() == "x"
    with pytest.raises(RuntimeError), _atomic.staged_folder(tmp_path / "failed") as staging:
        (staging / "a.txt").write_text("x")
        raise RuntimeError
    assert sorted(p.name for p in tmp_path.iterdir()) == ["done"]
    with pytest.raises(ValueError, match="out: .* already exists"):
        _atomic.check_new_folder("out", tmp_path / "done")
