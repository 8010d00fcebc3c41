"""CasADi's per-element graph build (``ArrayOps.per_element``) against building the same function
scalar by scalar on the object arrays (the reference path, and what NumPy and torch run)."""

from __future__ import annotations

import casadi as ca
import numpy as np

from dcil_opt import CASADI, NUMPY
from dcil_opt.geometry import signed_distance_to_polyline
from dcil_opt.ops import ArrayOps, CasadiOps, array_to_symbolic, symbolic_to_array


class ScalarByScalarCasadi(CasadiOps):
    """CasADi ops that build every function scalar by scalar (the reference)."""

    per_element = ArrayOps.per_element


def _symbols(name: str, shape: tuple[int, ...]) -> tuple[ca.SX, np.ndarray]:
    symbol = ca.SX.sym(name, int(np.prod(shape)))
    return symbol, symbolic_to_array(symbol).reshape(shape)


def _function(ops: CasadiOps, px, py, polyline) -> tuple[ca.Function, tuple[int, ...]]:
    (sx, x), (sy, y), (sp, p) = _symbols("x", px), _symbols("y", py), _symbols("p", polyline)
    value = signed_distance_to_polyline(x, y, p, ops)
    return ca.Function("d", [sx, sy, sp], [array_to_symbolic(value)]), value.shape


def test_per_element_build_is_the_scalar_build_value_for_value():
    # Two polylines (a batch axis) against 3 x 4 points broadcast over them, as the lane corridor does.
    shapes = ((1, 3, 4), (1, 3, 4), (2, 1, 6, 2))
    fast, fast_shape = _function(CASADI, *shapes)
    reference, reference_shape = _function(ScalarByScalarCasadi(), *shapes)
    assert fast_shape == reference_shape == (2, 3, 4)
    assert fast.n_instructions() == reference.n_instructions()  # the same graph, not a bigger one
    rng = np.random.default_rng(3)
    for _ in range(20):
        px, py = rng.normal(0, 4, 12), rng.normal(0, 4, 12)
        polyline = np.cumsum(rng.normal(0, 2, (2, 6, 2)), axis=1)
        expected = np.asarray(reference(px, py, polyline.ravel()))
        assert np.array_equal(np.asarray(fast(px, py, polyline.ravel())), expected)
        # and NumPy, which evaluates the function on the arrays directly
        numeric = signed_distance_to_polyline(px.reshape(1, 3, 4), py.reshape(1, 3, 4),
                                              polyline.reshape(2, 1, 6, 2), NUMPY)
        np.testing.assert_allclose(numeric.ravel(), expected.ravel(), rtol=1e-12, atol=1e-12)
