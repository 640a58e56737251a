"""The potentials of eqs. (8)-(10): their listed properties, and gradients and Hessians against finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from controllers.potentials import (
    PotentialParams,
    collision_potential,
    connectivity_potential,
    fleet_potentials,
    pair_gradient_hessian,
    target_potential,
    wrap_angle,
)

PAPER = PotentialParams(r0=5.0, L=1.255, r=2.0, R=3.0, variant="paper", target_gain=0.02)
SMOOTH = PotentialParams(r0=5.0, L=1.255, r=2.0, R=3.0, variant="smooth")
VARIANTS = {"paper": PAPER, "smooth": SMOOTH}
FD_STEP = 1e-6

coord = st.floats(-12, 12)
angle = st.floats(-7, 7)


def _position_part(p, q, psi=0.0):
    """P_i0 with the heading aligned (psi_tilde = 0): the part the properties of eq. (8) speak of."""
    return target_potential(p, np.array([q]), np.array([psi]))[0][0]


# --- eq. (8): P_i0 -----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("variant", VARIANTS)
@given(x=coord, y=coord)
@settings(max_examples=200, deadline=None)
def test_target_potential_is_zero_inside_and_positive_outside_the_region(variant, x, y):
    """Properties 1 and 2 of eq. (8): P_i0 = 0 if R_Ti <= 0, P_i0 > 0 if R_Ti > 0."""
    p = VARIANTS[variant]
    g = x * x + y * y - p.r0**2
    assume(abs(g) > 1e-6)
    P = _position_part(p, (x, y))
    assert (P == 0.0) if g < 0 else (P > 0.0)


@pytest.mark.parametrize("variant", VARIANTS)
@given(direction=st.floats(-np.pi, np.pi))
@settings(max_examples=50, deadline=None)
def test_target_potential_grows_without_bound_away_from_the_region(variant, direction):
    """Property 3 of eq. (8): P_i0 -> infinity as R_Ti -> infinity (and it increases along every ray)."""
    p = VARIANTS[variant]
    u = np.array([np.cos(direction), np.sin(direction)])
    values = [_position_part(p, d * u) for d in (6.0, 10.0, 100.0, 1e4)]
    assert all(b > a for a, b in zip(values, values[1:]))
    assert values[-1] > 1e6


def test_paper_target_potential_jumps_at_the_boundary_and_the_smooth_one_does_not():
    """The defect of eq. (8) that makes the smooth variant the default: with a heading error, P_i0 jumps from 0."""
    inside, outside = np.array([[4.999999, 0.0]]), np.array([[5.000001, 0.0]])
    psi = np.array([0.8])
    jump_paper = target_potential(PAPER, outside, psi)[0][0] - target_potential(PAPER, inside, psi)[0][0]
    jump_smooth = target_potential(SMOOTH, outside, psi)[0][0] - target_potential(SMOOTH, inside, psi)[0][0]
    assert jump_paper == pytest.approx(0.5 * PAPER.target_gain * 0.8**4, rel=1e-3)
    assert abs(jump_smooth) < 1e-12


def test_smooth_target_potential_corrects_heading_inside_the_region_and_the_paper_one_does_not():
    q, psi = np.array([[1.0, 1.0]]), np.array([0.5])
    assert target_potential(PAPER, q, psi)[1][0, 2] == 0.0
    assert target_potential(SMOOTH, q, psi)[1][0, 2] == pytest.approx(SMOOTH.heading_gain * np.sin(0.5))


def test_heading_errors_are_taken_on_the_circle():
    q = np.array([[7.0, 0.0], [7.0, 0.0]])
    for p in (PAPER, SMOOTH):
        P, grad, _ = target_potential(p, q, np.array([0.3, 0.3 + 2 * np.pi]))
        assert P[0] == pytest.approx(P[1]) and grad[0] == pytest.approx(grad[1])


@pytest.mark.parametrize("variant", VARIANTS)
@given(x=coord, y=coord, psi=angle)
@settings(max_examples=100, deadline=None)
def test_target_potential_gradient_and_hessian_match_finite_differences(variant, x, y, psi):
    p = VARIANTS[variant]
    d = np.hypot(x, y)
    assume(abs(d - p.r0) > 1e-3 and abs(abs(wrap_angle(psi)) - np.pi) > 1e-3)
    if variant == "paper":
        assume(d > p.r0)  # the paper's P_i0 is discontinuous at the boundary: differentiate away from it

    def value(eta):
        return target_potential(p, eta[None, :2], eta[None, 2:3][0])[0][0]

    def gradient(eta):
        return target_potential(p, eta[None, :2], eta[None, 2:3][0])[1][0]

    eta = np.array([x, y, psi])
    _, grad, hess = target_potential(p, eta[None, :2], eta[None, 2])
    fd_grad = np.array([(value(eta + FD_STEP * e) - value(eta - FD_STEP * e)) / (2 * FD_STEP) for e in np.eye(3)])
    fd_hess = np.array([(gradient(eta + FD_STEP * e) - gradient(eta - FD_STEP * e)) / (2 * FD_STEP) for e in np.eye(3)]).T
    np.testing.assert_allclose(grad[0], fd_grad, rtol=1e-5, atol=1e-6 * (1 + np.abs(fd_grad).max()))
    np.testing.assert_allclose(hess[0], fd_hess, rtol=1e-5, atol=1e-6 * (1 + np.abs(fd_hess).max()))


# --- eq. (9): P_ij; eq. (10): Q_ij --------------------------------------------------------------------------------


@pytest.mark.parametrize("variant", VARIANTS)
@given(d1=st.floats(1.26, 3.5), d2=st.floats(1.26, 3.5))
@settings(max_examples=200, deadline=None)
def test_collision_potential_properties(variant, d1, d2):
    """Eq. (9): 1) zero beyond r; 2) positive within r; 3) increasing as ||q_ij|| decreases within r."""
    p = VARIANTS[variant]
    P1, P2 = collision_potential(p, np.array([d1 * d1, d2 * d2]))[0]
    for d, P in ((d1, P1), (d2, P2)):
        assert (P == 0.0) if d > p.r else (P > 0.0 or np.isclose(d, p.r))
    if d1 < d2 <= p.r:
        assert P1 > P2


@pytest.mark.parametrize("variant", VARIANTS)
def test_collision_potential_tends_to_infinity_at_contact(variant):
    """Property 4 of eq. (9): P_ij -> infinity as ||q_ij|| -> L."""
    p = VARIANTS[variant]
    values = collision_potential(p, (p.L + np.array([1e-1, 1e-3, 1e-5])) ** 2)[0]
    assert np.all(np.diff(values) > 0) and values[-1] > 10 * values[0]


@given(d1=st.floats(0.0, 2.9999), d2=st.floats(0.0, 2.9999))
@settings(max_examples=200, deadline=None)
def test_connectivity_potential_properties(d1, d2):
    """Eq. (10): finite, continuous and differentiable on [0, R); increasing in ||q_ij||; -> infinity at R."""
    Q, dQ, _ = connectivity_potential(SMOOTH, np.array([d1 * d1, d2 * d2]))
    assert np.all(np.isfinite(Q)) and np.all(dQ >= 0)
    if d1 + 1e-3 < d2:  # Q ~ ||q||^4 near 0: closer distances underflow to equal doubles
        assert Q[0] < Q[1]
    near = connectivity_potential(SMOOTH, (3.0 - np.array([1e-1, 1e-3, 1e-5])) ** 2)[0]
    assert np.all(np.diff(near) > 0) and near[-1] > 10 * near[0]


def test_barriers_stay_finite_outside_their_domains():
    for p in (PAPER, SMOOTH):
        for s in (0.0, p.L**2, 0.5 * p.L**2):
            assert np.all(np.isfinite(collision_potential(p, np.array([s]))))
        for s in (p.R**2, 2 * p.R**2):
            assert np.all(np.isfinite(connectivity_potential(p, np.array([s]))))


@pytest.mark.parametrize("variant", VARIANTS)
def test_paper_collision_hessian_jumps_at_r_and_the_smooth_one_is_continuous(variant):
    p = VARIANTS[variant]
    s = np.array([(p.r - 1e-9) ** 2, (p.r + 1e-9) ** 2])
    ddP = collision_potential(p, s)[2]
    if variant == "paper":
        assert ddP[0] == pytest.approx(2 * p.collision_gain / (p.r**2 - p.L**2) ** 2, rel=1e-6) and ddP[1] == 0
    else:
        assert abs(ddP[0] - ddP[1]) < 1e-6


@pytest.mark.parametrize("kind", ["collision", "connectivity"])
@pytest.mark.parametrize("variant", VARIANTS)
@given(qx=st.floats(-2.9, 2.9), qy=st.floats(-2.9, 2.9))
@settings(max_examples=100, deadline=None)
def test_pair_gradient_and_hessian_match_finite_differences(kind, variant, qx, qy):
    p = VARIANTS[variant]
    fn = collision_potential if kind == "collision" else connectivity_potential
    d = np.hypot(qx, qy)
    assume(p.L + 1e-2 < d < p.R - 1e-2 and abs(d - p.r) > 1e-3)

    def value(q):
        return fn(p, np.array([q @ q]))[0][0]

    def grad_hess(q):
        _, dP, ddP = fn(p, np.array([q @ q]))
        g, h = pair_gradient_hessian(dP, ddP, q[None])
        return g[0], h[0]

    q = np.array([qx, qy])
    g, h = grad_hess(q)
    fd_g = np.array([(value(q + FD_STEP * e) - value(q - FD_STEP * e)) / (2 * FD_STEP) for e in np.eye(2)])
    fd_h = np.array([(grad_hess(q + FD_STEP * e)[0] - grad_hess(q - FD_STEP * e)[0]) / (2 * FD_STEP) for e in np.eye(2)]).T
    np.testing.assert_allclose(g, fd_g, rtol=1e-5, atol=1e-7 * (1 + np.abs(fd_g).max()))
    np.testing.assert_allclose(h, fd_h, rtol=1e-4, atol=1e-6 * (1 + np.abs(fd_h).max()))


# --- V1 and grad V1 (after eq. 20) --------------------------------------------------------------------------------


@pytest.mark.parametrize("variant", VARIANTS)
@given(seed=st.integers(0, 10_000))
@settings(max_examples=30, deadline=None)
def test_grad_v1_with_the_factor_2_is_the_gradient_of_v1(variant, seed):
    """grad_{eta_i} V1 = dP_i0 + 2 sum dP_ij + 2 sum dQ_ij is exactly dV1/deta_i for the ordered-sum V1."""
    p = VARIANTS[variant]
    rng = np.random.default_rng(seed)
    base = np.array([[-2.0, 0.0], [0.0, 0.0], [1.6, 0.4], [0.3, 1.8], [-1.2, 1.6]])
    eta = np.concatenate([base + rng.uniform(-0.15, 0.15, base.shape), rng.uniform(-3, 3, (5, 1))], axis=1)
    if seed % 3 == 0:
        eta[:, :2] *= 1.0 + rng.uniform(0, 2)  # spread out: some vessels outside r0, some pairs apart
    eta_d = np.array([rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-3, 3)])
    g_edges = np.array([[0, 1], [1, 2], [1, 3], [3, 4]])
    q = eta[:, :2]
    dist = np.sqrt(((q[:, None] - q[None]) ** 2).sum(-1))[np.triu_indices(5, 1)]
    assume(np.all(dist > p.L + 0.05) and np.all(np.abs(dist - p.r) > 1e-3))
    assume(all(np.linalg.norm(q[i] - q[j]) < p.R - 0.05 for i, j in g_edges))
    dq0 = np.linalg.norm(q - eta_d[:2], axis=1)
    assume(np.all(np.abs(dq0 - p.r0) > 1e-3))
    if variant == "paper":
        assume(np.all(dq0 > p.r0) or np.all(dq0 < p.r0))
    grad = fleet_potentials(p, eta, eta_d, g_edges)["grad"]
    fd = np.zeros_like(eta)
    for i in range(5):
        for k in range(3):
            e = np.zeros_like(eta)
            e[i, k] = FD_STEP
            fd[i, k] = (fleet_potentials(p, eta + e, eta_d, g_edges)["V1"] - fleet_potentials(p, eta - e, eta_d, g_edges)["V1"]) / (2 * FD_STEP)
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-6 * (1 + np.abs(fd).max()))
    full, light = fleet_potentials(p, eta, eta_d, g_edges), fleet_potentials(p, eta, eta_d, g_edges, gradient=False)
    assert light["grad"] is None and light["V1"] == full["V1"]  # the monitor's V1-only call gives the same V1
    for key in ("P0", "P_pairs", "Q"):
        np.testing.assert_array_equal(light[key], full[key])
