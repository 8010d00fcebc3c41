"""The closest-segment distance against its reference: every segment's signed distance, then the
closest one's (the formulation before the speed work, written out plainly here).

The production form selects the closest segment's geometry first and evaluates one segment, so its
derivatives go through one segment; it must give the same values, and CasADi the same Jacobian.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import torch
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from dcil_opt import CASADI, NUMPY, TORCH
from dcil_opt.geometry import signed_distance_to_polyline
from dcil_opt.ops import DISTANCE_EPS, array_to_symbolic, symbolic_to_array


def reference_signed_distance(px: float, py: float, polyline: np.ndarray) -> float:
    """Signed distance of one point: each segment's distance and side, the closest segment's value."""
    normals = []
    for a, b in zip(polyline[:-1], polyline[1:]):
        d = b - a
        normals.append(np.array([-d[1], d[0]]) / math.hypot(*d))
    best_distance, best_signed = math.inf, math.nan
    for j, (a, b) in enumerate(zip(polyline[:-1], polyline[1:])):
        d, rel = b - a, np.array([px, py]) - a
        raw = float(rel @ d) / float(d @ d)
        along = min(max(raw, 0.0), 1.0)
        if 0.0 < raw < 1.0:  # on a vertex (raw 0 or 1) the vertex form, as the package
            distance, side = abs(float(normals[j] @ rel)), float(normals[j] @ rel)
        else:
            off = rel - along * d
            distance = math.sqrt(off @ off + DISTANCE_EPS)  # the package's smoothed norm
            vertex = normals[j] + normals[max(j - 1, 0)] if raw < 0 else normals[j] + normals[min(j + 1, len(normals) - 1)]
            side = float(vertex @ (rel - along * d))
        if distance < best_distance:
            best_distance, best_signed = distance, (distance if side >= 0 else -distance)
    return best_signed


coordinate = st.floats(-30, 30, allow_nan=False)


@settings(max_examples=150, deadline=None)
@given(points=st.lists(st.tuples(coordinate, coordinate), min_size=2, max_size=9, unique=True),
       px=coordinate, py=coordinate)
def test_the_closest_segment_form_equals_the_every_segment_reference(points, px, py):
    polyline = np.array(points, float)
    assume(np.all(np.hypot(*np.diff(polyline, axis=0).T) > 1e-2))  # degenerate ones are refused at validation
    got = signed_distance_to_polyline(np.array([px]), np.array([py]), polyline, NUMPY)[0]
    expected = reference_signed_distance(px, py, polyline)
    # Two segments equally close may both be chosen (the reference compares smoothed norms, the
    # package squared ones); their values differ by rounding and at most the norm's smoothing.
    assert abs(got - expected) <= 1e-9 * max(1.0, abs(expected)) + math.sqrt(DISTANCE_EPS)


def _lane(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    xs = np.sort(rng.uniform(-10, 20, 11)) + np.arange(11)
    polyline = np.stack([xs, rng.normal(scale=1.5, size=11)], axis=-1)
    return polyline, rng.uniform(-12, 32, 40), rng.normal(scale=4.0, size=40)


def test_torch_and_casadi_give_the_numpy_values_and_one_jacobian():
    for seed in range(3):
        polyline, px, py = _lane(seed)
        values = signed_distance_to_polyline(px, py, polyline, NUMPY)
        assert np.allclose(values, [reference_signed_distance(x, y, polyline) for x, y in zip(px, py)], atol=1e-12)
        tx, ty = torch.tensor(px, requires_grad=True), torch.tensor(py, requires_grad=True)
        torch_values = signed_distance_to_polyline(tx, ty, torch.tensor(polyline), TORCH)
        torch_values.sum().backward()
        x, y = ca.SX.sym("x", len(px)), ca.SX.sym("y", len(py))
        expression = array_to_symbolic(signed_distance_to_polyline(symbolic_to_array(x), symbolic_to_array(y),
                                                                   polyline, CASADI))
        function = ca.Function("d", [x, y], [expression, ca.jacobian(expression, x), ca.jacobian(expression, y)])
        casadi_values, jac_x, jac_y = (np.asarray(a) for a in function(px, py))
        assert np.allclose(torch_values.detach().numpy(), values, atol=1e-12)
        assert np.allclose(casadi_values.ravel(), values, atol=1e-12)
        # The distance to one point depends on that point only, and the gradients of both agree.
        assert np.allclose(jac_x, np.diag(np.diag(jac_x))) and np.allclose(jac_y, np.diag(np.diag(jac_y)))
        assert np.allclose(np.diag(jac_x), tx.grad.numpy(), atol=1e-12)
        assert np.allclose(np.diag(jac_y), ty.grad.numpy(), atol=1e-12)
        # ... and they are the reference's slope (central differences, away from its kinks).
        step = 1e-6
        slope_x = [(reference_signed_distance(a + step, b, polyline) - reference_signed_distance(a - step, b, polyline))
                   / (2 * step) for a, b in zip(px, py)]
        assert np.median(np.abs(np.diag(jac_x) - slope_x)) < 1e-6
        assert np.mean(np.abs(np.diag(jac_x) - slope_x) < 1e-5) > 0.9


class _RecordEverything(type(TORCH)):
    """torch with nothing detached: the reference of the detached selection and side."""

    def stop_gradient(self, x):
        return x


def test_torch_detaching_the_selection_keeps_values_and_two_derivatives_bit_for_bit():
    # The correction differentiates the distance twice (its step, then the loss through it): the
    # detached selection, side and projection must leave both derivatives exactly as they were.
    for seed in range(3):
        polyline, px, py = _lane(seed)
        results = []
        for ops in (TORCH, _RecordEverything()):
            points = torch.tensor(np.stack([px, py]), requires_grad=True)
            distance = signed_distance_to_polyline(points[0], points[1], torch.tensor(polyline), ops)
            (slope,) = torch.autograd.grad(torch.relu(distance + 1.0).pow(2).sum(), points, create_graph=True)
            (curvature,) = torch.autograd.grad(slope.pow(2).sum(), points)
            results.append((distance.detach(), slope.detach(), curvature))
        # Points on both sides, inside segments and beyond their ends, are all exercised.
        assert (results[0][0] > 0).any() and (results[0][0] < 0).any()
        assert results[0][2].abs().sum() > 0
        for fast, reference in zip(*results):
            assert torch.equal(fast, reference)
