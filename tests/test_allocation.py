"""Thrust allocation (harness/truth/allocation.py) against scipy's bounded-variable least squares, the maps it inverts
(harness/truth/thrusters.py) and values worked out by hand."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from harness.truth import thrusters
from harness.truth.allocation import REGULARISATION, Allocator, box_least_squares
from harness.truth.params import CYBERSHIP2_THRUSTERS as P

LIMITS = np.array([P.n_max, P.n_max, P.n3_max, P.delta_max, P.delta_max])


def random_cases(n, seed=1):
    rng = np.random.default_rng(seed)
    tau = rng.normal(0.0, 1.5, (n, 3)) * [1.0, 0.7, 0.5]
    actual = rng.uniform(-1.0, 1.0, (n, 5)) * LIMITS
    u_r = rng.uniform(-0.4, 1.0, n)
    return tau, actual, u_r


def test_wls_is_scipys_bounded_least_squares():
    """min ||B f - tau||^2 + lambda ||f||^2 over the box: the compiled active set against lsq_linear (BVLS) on 400
    random cases, most of them saturated: a cost no higher (to 1e-12), the same tau made to 1e-6 (N, N m) and f to 1e-5 N
    (the cost is nearly flat along the box's faces, lambda = 1e-8, where the two solvers' tolerances differ)."""
    allocator = Allocator()
    tau, actual, u_r = random_cases(400)
    out = allocator(tau, actual, u_r)
    assert allocator.failed == 0
    A = np.vstack([allocator.B, np.sqrt(REGULARISATION) * np.eye(5)])
    worst_f, worst_tau, worst_cost = 0.0, 0.0, -np.inf
    for i in range(len(tau)):
        lo, hi = out.lb[i].copy(), out.ub[i].copy()
        hi[hi <= lo] = lo[hi <= lo] + 1e-300  # lsq_linear wants lb < ub: a pinned rudder
        b = np.concatenate([tau[i], np.zeros(5)])
        ref = lsq_linear(A, b, bounds=(lo, hi), method="bvls", tol=1e-14)
        f = out.forces[i]
        assert np.all(f >= out.lb[i]) and np.all(f <= out.ub[i])
        worst_f = max(worst_f, np.abs(ref.x - f).max())
        worst_tau = max(worst_tau, np.abs(allocator.B @ (ref.x - f)).max())
        worst_cost = max(worst_cost, np.sum((A @ f - b) ** 2) - np.sum((A @ ref.x - b) ** 2))
    assert worst_cost < 1e-12 and worst_tau < 1e-6 and worst_f < 1e-5  # measured: 5e-15, 6e-8 and 4e-7
    assert 0.3 < out.saturated.mean() < 1.0  # the cases test both


def test_box_least_squares_on_a_hand_worked_case():
    # H = I: the solution is g clipped to the box
    H = np.eye(3)
    g = np.array([[2.0, -3.0, 0.5]])
    x = np.empty((1, 3))
    box_least_squares(H, H, g, np.array([[-1.0, -1.0, -1.0]]), np.array([[1.0, 1.0, 1.0]]), x)
    np.testing.assert_allclose(x, [[1.0, -1.0, 0.5]])


def test_the_commands_give_the_allocated_forces():
    """n, n3 and delta inverted from f give f again through the forward maps (at u_r and the bounds' inflow)."""
    tau, actual, u_r = random_cases(300, seed=2)
    out = Allocator()(tau, actual, u_r)
    x = out.command
    assert np.all(np.abs(x) <= LIMITS + 1e-12)
    np.testing.assert_allclose(thrusters.propeller_thrust(x[:, :2], u_r[:, None]), out.forces[:, :2], atol=1e-10)
    np.testing.assert_allclose(thrusters.bow_thrust(x[:, 2]), out.forces[:, 2], atol=1e-12)
    np.testing.assert_allclose(thrusters.rudder_lift(x[:, 3:], out.u_rud), out.forces[:, 3:], atol=1e-10)
    # the inflow the bounds assume is the present thrust's
    present = thrusters.propeller_thrust(actual[:, :2], u_r[:, None])
    np.testing.assert_allclose(out.u_rud, thrusters.rudder_inflow(present, u_r[:, None]), atol=1e-14)


def test_an_attainable_tau_is_met_and_a_backward_propeller_gets_no_rudder_lift():
    allocator = Allocator()
    # underway at 0.5 m/s with 20 rev/s: a moderate tau is attainable exactly
    actual = np.array([[20.0, 20.0, 0.0, 0.0, 0.0], [-20.0, 20.0, 0.0, 0.0, 0.0]])
    u_r = np.array([0.5, 0.5])
    tau = np.array([[1.0, 0.2, -0.1], [1.0, 0.2, -0.1]])
    out = allocator(tau, actual, u_r)
    assert out.error[0] < 1e-6 and not out.saturated[0]
    # vessel 2's propeller 1 pushes backward (n = -20): rudder 1 is asked for nothing
    assert out.lb[1, 3] == out.ub[1, 3] == 0.0 and out.forces[1, 3] == 0.0 and out.command[1, 3] == 0.0
    # the rudder's bound: c_max u_rud^2, c_max at min(35 deg, L_d / (2 L_dd)) = 31.6 deg ahead
    d_star = P.L_d_ahead / (2 * P.L_dd_ahead)
    assert np.degrees(d_star) == pytest.approx(31.57, abs=0.01)
    c_max = P.L_d_ahead * d_star - P.L_dd_ahead * d_star**2
    assert out.ub[0, 3] == pytest.approx(c_max * out.u_rud[0, 0] ** 2, rel=1e-12)


def test_at_rest_only_the_propellers_and_the_bow_thruster_can_turn_the_ship():
    """n = 0 and u_r = 0: no inflow, so no lift; yaw comes from the propellers' differential and the bow thruster."""
    out = Allocator()(np.array([[0.0, 0.0, 0.3]]), np.zeros((1, 5)), np.zeros(1))
    assert out.ub[0, 3] == out.ub[0, 4] == 0.0
    f = out.forces[0]
    assert out.error[0] < 1e-6
    assert f[0] == pytest.approx(-f[1], rel=1e-6) and f[2] > 0.0


def test_the_pseudo_inverse_baseline():
    tau, actual, u_r = random_cases(200, seed=3)
    wls, pinv = Allocator(method="wls")(tau, actual, u_r), Allocator(method="pseudo_inverse")(tau, actual, u_r)
    base = Allocator(method="pseudo_inverse")
    expected = np.clip(tau @ np.linalg.pinv(base.B).T, wls.lb, wls.ub)
    np.testing.assert_allclose(pinv.forces, expected, atol=1e-12)
    # on the same box, the least-squares error is never worse than the clipped pseudo-inverse's
    assert np.all(wls.error <= pinv.error + 1e-6)  # (+ the regularisation's bias, ~1e-7 N)
    assert wls.error.mean() < 0.8 * pinv.error.mean()


def test_an_unknown_method_is_refused():
    with pytest.raises(ValueError, match="pseudo_inverse"):
        Allocator(method="qp")


def test_the_relative_surge_speed_is_computed_from_the_state_and_the_current():
    """What FleetEnv passes (eta, nu and the current's velocity) gives the allocation of u_r = u - (R^T V_c)_x."""
    rng = np.random.default_rng(5)
    n = 20
    eta = np.column_stack([rng.normal(size=(n, 2)), rng.uniform(-np.pi, np.pi, n)])
    nu = rng.normal(0.0, 0.4, (n, 3))
    vc = np.array([0.12, -0.07])
    tau, actual, _ = random_cases(n, seed=6)
    u_r = nu[:, 0] - (np.cos(eta[:, 2]) * vc[0] + np.sin(eta[:, 2]) * vc[1])
    a = Allocator()(tau, actual, eta=eta, nu=nu, current=vc)
    got = (a.u_r.copy(), a.command.copy(), a.forces.copy())
    b = Allocator()(tau, actual, u_r)
    np.testing.assert_allclose(got[0], u_r, atol=1e-15)
    np.testing.assert_allclose(got[1], b.command, atol=1e-12)
    np.testing.assert_allclose(got[2], b.forces, atol=1e-12)
