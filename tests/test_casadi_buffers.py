"""FastFunction: the same numbers as calling the CasADi Function, dense and sparse outputs."""

import numpy as np
import pytest

from kneeopt.io.casadi_buffers import FastFunction


def test_fast_function_matches_the_function():
    import casadi as ca

    x, p = ca.SX.sym("x", 3), ca.SX.sym("p", 2)
    r = ca.vertcat(ca.sin(x[0]) * p[0], x[1] ** 3 - p[1], ca.if_else(x[2] > 0, x[2], -x[2]))
    J = ca.jacobian(r, x)                       # structurally diagonal: a sparse output
    M = ca.reshape(ca.vertcat(x, p, x[0] * p[1]), 2, 3)          # dense 2x3, column-major
    f = ca.Function("f", [x, p], [r, J, M])
    assert not f.sparsity_out(1).is_dense()
    fast = FastFunction(f)
    rng = np.random.default_rng(3)
    for _ in range(10):
        xv, pv = rng.normal(size=3), rng.normal(size=(2, 1))
        for a, b in zip(f(xv, pv), fast(xv, pv)):
            assert b.shape == a.shape and np.array_equal(np.array(a), b)
    first = fast(np.ones(3), np.ones(2))[0]
    fast(np.zeros(3), np.zeros(2))
    assert np.allclose(first.ravel(), [np.sin(1.0), 0.0, 1.0])  # results are not overwritten


def test_sparse_inputs_are_refused():
    import casadi as ca

    x = ca.SX.sym("x", ca.Sparsity.diag(2))
    with pytest.raises(ValueError, match="sparse"):
        FastFunction(ca.Function("g", [x], [ca.sum1(ca.sum2(x))]))
