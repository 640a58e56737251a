"""The MuJoCo fleet moves exactly as eqs. (1)-(2) of the paper say, checked against an independent integration."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from harness.truth import physics
from harness.loop import runner
from harness.truth.params import CYBERSHIP2
from tests.reference import integrate, single_vessel_scenario

DURATION = 30.0
POSITION_TOLERANCE = 1e-5  # m, after 30 s with RK4 at 0.01 s (the bound; measured about 1e-10)
HEADING_TOLERANCE = 1e-6  # rad

CASES = {
    # surge, sway and yaw forces together, switching at 10 s: exercises the x_g coupling (m23, m32)
    "turning_manoeuvre": dict(eta0=(0, 0, 0), nu0=(0, 0, 0), segments=[(0.0, (2.0, 0.5, 0.3)), (10.0, (1.0, -0.3, -0.2))]),
    # a constant earth-frame force [Fx, Fy, Mz] on a vessel that turns through it
    "constant_disturbance": dict(
        eta0=(0, 0, 0), nu0=(0, 0, 0), segments=[(0.0, (1.5, 0.0, 0.2))], force=(0.5, -0.2, 0.05)
    ),
    # a vessel that starts moving (u, v, r != 0) at psi != 0, in a disturbance
    "moving_start_rotated": dict(
        eta0=(1.0, -2.0, 0.8), nu0=(0.3, -0.1, 0.1), segments=[(0.0, (1.5, 0.2, 0.1))], force=(0.5, -0.2, 0.0)
    ),
    # a pure yaw moment on CyberShip II: m23 = m x_g != 0 and Y_r, N_v != 0 make it sway, exactly as eq. (2) says
    "pure_yaw_moment": dict(eta0=(0, 0, 0.3), nu0=(0, 0, 0), segments=[(0.0, (0.0, 0.0, 0.5))]),
}


def _run(case, duration=DURATION, **kwargs):
    force = case.get("force")
    disturbance = {"kind": "constant", "force": list(force)} if force else None
    scenario = single_vessel_scenario(case["eta0"], case["nu0"], case["segments"], duration, disturbance=disturbance, **kwargs)
    trajectory, _ = runner.run(scenario)
    return trajectory


def _reference(case, duration=DURATION, **terms):
    force = np.asarray(case.get("force", (0, 0, 0)), float)
    return integrate(case["eta0"], case["nu0"], case["segments"], duration, lambda t: force, **terms)


@pytest.mark.parametrize("name", CASES)
def test_mujoco_matches_an_independent_integration_of_eqs_1_2(name):
    case = CASES[name]
    traj = _run(case)
    ref = _reference(case)
    assert traj.t[-1] == DURATION
    position_error = np.hypot(*(traj.eta[-1, 0, :2] - ref[:2]))
    heading_error = abs(traj.eta[-1, 0, 2] - ref[2])
    velocity_error = np.max(np.abs(traj.nu[-1, 0] - ref[3:]))
    assert position_error < POSITION_TOLERANCE, position_error
    assert heading_error < HEADING_TOLERANCE, heading_error
    assert velocity_error < 1e-6, velocity_error
    # The run must actually have gone somewhere, or agreement would prove little.
    assert np.hypot(*(ref[:2] - np.asarray(case["eta0"][:2]))) > 0.05


@pytest.mark.parametrize("missing", ["coriolis", "damping"])
def test_the_comparison_detects_a_missing_term(missing):
    """The same comparison against eq. (2) with a term left out fails by orders of magnitude: the test can fail."""
    case = CASES["turning_manoeuvre"]
    traj = _run(case)
    wrong = _reference(case, **{missing: False})
    assert np.hypot(*(traj.eta[-1, 0, :2] - wrong[:2])) > 1000 * POSITION_TOLERANCE


def test_pure_yaw_moment_leaves_the_position_fixed_when_sway_and_yaw_are_decoupled():
    """With x_g = 0 and no sway-yaw coupling in M or D, a pure yaw moment turns the hull in place.

    (On CyberShip II itself m23 = m x_g - Y_rdot = 1.09 kg m and Y_r, N_v != 0, so a pure yaw moment does make it
    sway: that motion is checked against eq. (2) in ``pure_yaw_moment`` above.)
    """
    decoupled = CYBERSHIP2.replace(
        x_g=0.0, Y_rdot=0.0, N_vdot=0.0, Y_r=0.0, Y_absv_r=0.0, Y_absr_r=0.0, N_v=0.0, N_absv_v=0.0, N_absr_v=0.0
    )
    scenario = single_vessel_scenario((1.0, 2.0, 0.5), (0, 0, 0), [(0.0, (0.0, 0.0, 0.5))], 20.0)
    traj, _ = runner.run(scenario, params=decoupled)
    assert np.max(np.abs(traj.eta[:, 0, :2] - [1.0, 2.0])) < 1e-12
    assert np.max(np.abs(traj.nu[:, 0, :2])) < 1e-12
    assert traj.eta[-1, 0, 2] - 0.5 > 1.0  # it did turn
    # and CyberShip II itself does move under the same moment:
    traj_cs2, _ = runner.run(scenario)
    assert np.max(np.abs(traj_cs2.eta[:, 0, :2] - [1.0, 2.0])) > 1e-3


def test_surge_speed_settles_where_thrust_equals_damping():
    """Under a constant surge force X, u settles at the root of X = d11(u) u (eq. (2), straight line)."""
    X = 2.0
    p = CYBERSHIP2
    u_star = brentq(lambda u: (-p.X_u - p.X_absu_u * abs(u) - p.X_uuu * u * u) * u - X, 0.0, 5.0, xtol=1e-14)
    # The surge time constant near u* is m11 / (d(d11 u)/du) = 3.2 s: after 120 s the transient is e^-37 of u*.
    # The equilibrium does not depend on the step, so a coarse one will do.
    scenario = single_vessel_scenario((0, 0, 0), (0, 0, 0), [(0.0, (X, 0.0, 0.0))], 120.0, timestep=0.05)
    traj, _ = runner.run(scenario)
    assert abs(traj.nu[-1, 0, 0] - u_star) < 1e-9, (traj.nu[-1, 0, 0], u_star)
    assert np.max(np.abs(traj.nu[:, 0, 1:])) < 1e-12  # straight: no sway, no yaw
    assert 0.3 < u_star < 1.0  # a plausible model-ship speed (about 1 m/s top speed)


def test_sinusoidal_disturbance_matches_the_reference():
    case = dict(eta0=(0, 0, 0), nu0=(0.2, 0, 0), segments=[(0.0, (1.0, 0.0, 0.1))])
    amp, omega, phase = np.array([0.6, -0.4, 0.05]), 0.7, np.array([0.0, 0.5, 1.0])
    disturbance = {"kind": "sinusoidal", "components": [{"amplitude": amp.tolist(), "omega": omega, "phase": phase.tolist()}]}
    scenario = single_vessel_scenario(case["eta0"], case["nu0"], case["segments"], 20.0, disturbance=disturbance)
    traj, _ = runner.run(scenario)
    ref = integrate(case["eta0"], case["nu0"], case["segments"], 20.0, lambda t: amp * np.sin(omega * t + phase))
    assert np.hypot(*(traj.eta[-1, 0, :2] - ref[:2])) < POSITION_TOLERANCE
    assert abs(traj.eta[-1, 0, 2] - ref[2]) < HEADING_TOLERANCE


@pytest.mark.parametrize("integrator", ["Euler", "implicitfast"])
def test_other_integrators_converge_to_the_same_motion(integrator):
    """First-order integrators at a small step agree with eq. (2) to their (coarser) accuracy."""
    case = CASES["turning_manoeuvre"]
    traj = _run(case, duration=10.0, timestep=0.001, integrator=integrator)
    ref = _reference(case, duration=10.0)
    assert np.hypot(*(traj.eta[-1, 0, :2] - ref[:2])) < 1e-3


@pytest.mark.parametrize("backend", ["native", "numpy"])
def test_the_linearisation_is_that_of_the_independent_equations(backend):
    """Simulation.linearise (mjd_transitionFD through the hydrodynamics) against central differences of eqs. (1)-(2)
    written out in tests/reference.py, in MuJoCo's state x = [eta, eta_dot] and input tau, at a moving, turned state."""
    import dataclasses

    from tests.reference import rhs, rotation

    eta0, nu0, tau0 = np.array([1.0, 2.0, 0.7]), np.array([0.4, -0.1, 0.2]), np.array([3.0, 1.0, 0.5])
    scenario = single_vessel_scenario(tuple(eta0), tuple(nu0), [(0.0, tuple(tau0))], 1.0, timestep=0.001)
    scenario = dataclasses.replace(scenario, physics=dataclasses.replace(scenario.physics, hydrodynamics=backend))
    sim = physics.Simulation(scenario)
    assert sim.hydrodynamics_backend == backend
    sim.apply(tau0[None])
    sim.forward()
    sim.hydrodynamics.contact_count[0] = 3  # as if three contact rows of the run were waiting to be drained
    qacc = sim.data.qacc.copy()
    A, B = sim.linearise(eps=1e-6)
    assert sim.hydrodynamics.contact_count[0] == 3  # the run's contact log is untouched
    np.testing.assert_allclose(sim.data.qacc, qacc, rtol=1e-12, atol=1e-12)  # derived quantities of the state again

    def f(x, u):  # d/dt [eta, eta_dot]: eta_ddot = R (nu_dot + S(r) nu), S(r) nu = [-r v, r u, 0]
        eta, qdot = x[:3], x[3:]
        R = rotation(eta[2])
        nu = R.T @ qdot
        nu_dot = rhs(0.0, np.concatenate([eta, nu]), lambda _t: u, lambda _t: np.zeros(3), CYBERSHIP2)[3:]
        return np.concatenate([qdot, R @ (nu_dot + np.array([-nu[2] * nu[1], nu[2] * nu[0], 0.0]))])

    x0 = np.concatenate([eta0, rotation(eta0[2]) @ nu0])
    h = 1e-6
    A_ref = np.column_stack([(f(x0 + h * e, tau0) - f(x0 - h * e, tau0)) / (2 * h) for e in np.eye(6)])
    B_ref = np.column_stack([(f(x0, tau0 + h * e) - f(x0, tau0 - h * e)) / (2 * h) for e in np.eye(3)])
    # measured: 4e-8 of the largest entry, for both A and B
    np.testing.assert_allclose(A, A_ref, rtol=0, atol=1e-6 * np.abs(A_ref).max())
    np.testing.assert_allclose(B, B_ref, rtol=0, atol=1e-6 * np.abs(B_ref).max())
    np.testing.assert_array_equal(sim.eta()[0], eta0)  # the state is left as it was
    np.testing.assert_allclose(sim.nu()[0], nu0, rtol=0, atol=1e-15)
    assert sim.time == 0.0
    assert sim.model.opt.integrator == int(__import__("mujoco").mjtIntegrator.mjINT_RK4)
    sim.close()


# The coefficients of each [truth] factor, written out here from the definition (not imported from the
# harness): m and I_z; every added-mass coefficient; the linear damping; every other damping coefficient.
_TRUTH_GROUPS = {
    "mass": ("m", "I_z"),
    "added_mass": ("X_udot", "Y_vdot", "Y_rdot", "N_vdot", "N_rdot"),
    "linear_damping": ("X_u", "Y_v", "Y_r", "N_v", "N_r"),
    "nonlinear_damping": ("X_absu_u", "X_uuu", "Y_absv_v", "Y_absr_v", "Y_absv_r", "Y_absr_r", "N_absv_v",
                          "N_absr_v", "N_absv_r", "N_absr_r"),
}


@pytest.mark.parametrize("factors", [{"mass": 1.3}, {"added_mass": 0.5}, {"linear_damping": 0.7},
                                     {"nonlinear_damping": 1.6},
                                     {"mass": 0.8, "added_mass": 1.4, "linear_damping": 1.3, "nonlinear_damping": 0.6}])
def test_a_mismatched_truth_model_is_the_independent_integration_of_its_scaled_coefficients(factors):
    """[truth] factors scale the truth model: MuJoCo agrees with eqs. (1)-(2) integrated with the scaled table (to
    1e-5 m over 30 s), and not with the unscaled one; the controller's nominal model stays the table's."""
    from harness.truth.params import CYBERSHIP2
    from harness.loop.controller import context_for

    case = CASES["moving_start_rotated"]
    force = case["force"]
    scenario = single_vessel_scenario(case["eta0"], case["nu0"], case["segments"], DURATION,
                                      disturbance={"kind": "constant", "force": list(force)}, truth=factors)
    trajectory, sim = runner.run(scenario)
    scaled = CYBERSHIP2.replace(**{name: getattr(CYBERSHIP2, name) * f for group, f in factors.items()
                                   for name in _TRUTH_GROUPS[group]})
    ref = integrate(case["eta0"], case["nu0"], case["segments"], DURATION, lambda t: np.asarray(force, float), p=scaled)
    unscaled = integrate(case["eta0"], case["nu0"], case["segments"], DURATION, lambda t: np.asarray(force, float))
    final = trajectory.eta[-1, 0]
    assert np.linalg.norm(final[:2] - ref[:2]) < POSITION_TOLERANCE
    assert abs(final[2] - ref[2]) < HEADING_TOLERANCE
    assert np.linalg.norm(final[:2] - unscaled[:2]) > 1e-3  # the factors changed the motion
    np.testing.assert_array_equal(sim.params.mass_matrix, scaled.mass_matrix)
    np.testing.assert_array_equal(context_for(scenario).nominal.mass_matrix, CYBERSHIP2.mass_matrix)


def test_truth_factors_are_validated_with_their_key_paths():
    from harness.scenarios.scenario import ScenarioError

    case = CASES["turning_manoeuvre"]
    for truth, key in (({"mass": 0.0}, "truth.mass"), ({"linear_damping": -1.0}, "truth.linear_damping"),
                       ({"viscosity": 1.0}, "truth.viscosity")):
        with pytest.raises(ScenarioError, match=key.replace(".", "[.]")):
            single_vessel_scenario(case["eta0"], case["nu0"], case["segments"], 1.0, truth=truth)


CURRENT = {"kind": "constant", "speed": 0.2, "direction": 0.7}  # m/s, rad: toward north-east
V_C = 0.2 * np.array([np.cos(0.7), np.sin(0.7)])


@pytest.mark.parametrize("backend", ["native", "numpy"])
@pytest.mark.parametrize("name", ["turning_manoeuvre", "moving_start_rotated"])
def test_a_current_matches_the_independent_integration_in_relative_velocity(name, backend):
    """An open-loop manoeuvre in a uniform current: MuJoCo (both callbacks) against eq. (2) in nu_r = nu - nu_c,
    written out from the paper's C split into C_RB and C_A (tests/reference.py), to 1e-5 m over 30 s; and the
    same manoeuvre in still water is far from it, so the comparison can fail."""
    case = CASES[name]
    force = case.get("force")
    scenario = single_vessel_scenario(case["eta0"], case["nu0"], case["segments"], DURATION, current=CURRENT,
                                      hydrodynamics=backend,
                                      disturbance={"kind": "constant", "force": list(force)} if force else None)
    trajectory, sim = runner.run(scenario)
    assert sim.hydrodynamics_backend == backend  # the native case ran the compiled callback, not a fallback
    force = np.asarray(force if force else (0, 0, 0), float)
    ref = integrate(case["eta0"], case["nu0"], case["segments"], DURATION, lambda t: force, current=V_C)
    still = integrate(case["eta0"], case["nu0"], case["segments"], DURATION, lambda t: force)
    final = trajectory.eta[-1, 0]
    assert np.linalg.norm(final[:2] - ref[:2]) < POSITION_TOLERANCE
    assert abs(final[2] - ref[2]) < HEADING_TOLERANCE
    assert np.max(np.abs(trajectory.nu[-1, 0] - ref[3:])) < 1e-6
    assert np.linalg.norm(ref[:2] - still[:2]) > 1.0  # the current moved it by metres


def test_a_uniform_current_is_still_water_seen_from_the_moving_frame():
    """Galilean invariance: the same manoeuvre, started with the same velocity relative to the water, gives in a
    current the still-water track carried along by V_c t, and the same heading and relative velocity."""
    case = CASES["turning_manoeuvre"]
    eta0, psi0 = np.array([1.0, 2.0, 0.4]), 0.4
    nu0 = np.array([0.2, 0.05, 0.0])
    c, s = np.cos(psi0), np.sin(psi0)
    nu_c0 = np.array([c * V_C[0] + s * V_C[1], -s * V_C[0] + c * V_C[1], 0.0])  # R(psi0)^T [V_c, 0]
    still, _ = runner.run(single_vessel_scenario(eta0, nu0, case["segments"], DURATION))
    moving, _ = runner.run(single_vessel_scenario(eta0, nu0 + nu_c0, case["segments"], DURATION, current=CURRENT))
    drift = moving.t[:, None] * V_C[None, :]
    np.testing.assert_allclose(moving.eta[:, 0, :2] - drift, still.eta[:, 0, :2], atol=1e-9)
    np.testing.assert_allclose(moving.eta[:, 0, 2], still.eta[:, 0, 2], atol=1e-10)
    psi = moving.eta[:, 0, 2]
    rel_u = moving.nu[:, 0, 0] - (np.cos(psi) * V_C[0] + np.sin(psi) * V_C[1])
    np.testing.assert_allclose(rel_u, still.nu[:, 0, 0], atol=1e-9)


def test_a_vessel_without_thrust_drifts_with_the_current():
    """At rest relative to the water, a vessel with no thrust drifts at exactly V_c; at rest over ground, the
    current's drag carries it up to V_c."""
    eta0 = (0.0, 0.0, 0.3)
    c, s = np.cos(0.3), np.sin(0.3)
    with_water = (c * V_C[0] + s * V_C[1], -s * V_C[0] + c * V_C[1], 0.0)
    drifting, _ = runner.run(single_vessel_scenario(eta0, with_water, [(0.0, (0, 0, 0))], DURATION, current=CURRENT))
    np.testing.assert_allclose(drifting.eta[-1, 0, :2], DURATION * V_C, atol=1e-9)
    np.testing.assert_allclose(drifting.eta[:, 0, 2], 0.3, atol=1e-12)
    at_rest, _ = runner.run(single_vessel_scenario(eta0, (0, 0, 0), [(0.0, (0, 0, 0))], 120.0, current=CURRENT))
    ref = integrate(eta0, (0, 0, 0), [(0.0, (0, 0, 0))], 120.0, current=V_C)
    assert np.linalg.norm(at_rest.eta[-1, 0, :2] - ref[:2]) < POSITION_TOLERANCE
    velocity = np.gradient(at_rest.eta[:, 0, :2], at_rest.t, axis=0)
    lag = np.linalg.norm(velocity - V_C, axis=1)  # how far it is from moving with the water
    k30, k120 = np.searchsorted(at_rest.t, [30.0, 120.0 - 1e-9])
    assert lag[k120] < lag[k30] < 0.5 * np.linalg.norm(V_C) and lag[k120] < 0.05 * np.linalg.norm(V_C)


@pytest.mark.parametrize("current, expected", [
    ({"kind": "constant"}, "current.speed: missing"),
    ({"kind": "constant", "speed": -0.1}, "current.speed"),
    ({"kind": "river", "speed": 0.1}, "current.kind"),
    ({"kind": "none", "speed": 0.1}, "current.speed"),
])
def test_a_bad_current_is_one_line_with_its_key_path(current, expected):
    from harness.scenarios.schema import ScenarioError

    with pytest.raises(ScenarioError) as info:
        single_vessel_scenario((0, 0, 0), (0, 0, 0), [(0.0, (0, 0, 0))], 1.0, current=current)
    assert any(p.startswith(expected) for p in info.value.problems), info.value.problems


GM_CURRENT = {"kind": "gauss_markov", "speed": 0.15, "direction": 0.5, "speed_sigma": 0.05,
              "direction_sigma": 0.3, "time_constant": 5.0, "period": 0.5}


@pytest.mark.parametrize("backend", ["native", "numpy"])
def test_a_gauss_markov_current_matches_the_independent_integration(backend):
    """A changing current adds M_A R^T V_c_dot: MuJoCo against eq. (2) in nu_r with nu_c_dot = -S(r) nu_c +
    R^T V_c_dot (tests/reference.py), driven by the same current signal, to 1e-5 m over 30 s."""
    from harness.truth.disturbances import make_current

    case = CASES["turning_manoeuvre"]
    scenario = single_vessel_scenario(case["eta0"], case["nu0"], case["segments"], DURATION, current=GM_CURRENT,
                                      hydrodynamics=backend)
    trajectory, sim = runner.run(scenario)
    current = make_current("gauss_markov", scenario.current.params, seed=scenario.seed, duration=DURATION)
    np.testing.assert_array_equal(current.samples, sim.current.samples)
    ref = integrate(case["eta0"], case["nu0"], case["segments"], DURATION, current=current, max_step=0.05)
    steady = integrate(case["eta0"], case["nu0"], case["segments"], DURATION, current=current.velocity(0.0))
    final = trajectory.eta[-1, 0]
    assert np.linalg.norm(final[:2] - ref[:2]) < POSITION_TOLERANCE
    assert abs(final[2] - ref[2]) < HEADING_TOLERANCE
    assert np.max(np.abs(trajectory.nu[-1, 0] - ref[3:])) < 1e-6
    assert np.linalg.norm(ref[:2] - steady[:2]) > 0.1  # the current's changes moved it
    assert sim.hydrodynamics_backend == backend  # the native case ran the compiled callback, not a fallback


def test_the_gauss_markov_current_has_its_stated_statistics_and_seed():
    """Speed and direction are first-order Gauss-Markov: over a long record their means, stationary standard
    deviations and the correlation at lag T are the stated ones (each within 3 standard errors); the seed repeats
    the record and another seed changes it."""
    from harness.truth.disturbances import GaussMarkovCurrent

    T, period, duration = 5.0, 0.5, 100_000.0
    current = GaussMarkovCurrent(1.0, 0.5, 0.05, 0.3, T, period, duration, seed=3)
    speed = np.hypot(current.samples[:, 0], current.samples[:, 1])
    direction = np.arctan2(current.samples[:, 1], current.samples[:, 0])
    n_eff = duration / (2 * T)  # independent stretches of a process with correlation time T
    for x, mean, sigma in ((speed, 1.0, 0.05), (direction, 0.5, 0.3)):
        assert abs(x.mean() - mean) < 3 * sigma / np.sqrt(n_eff)
        assert abs(x.std() - sigma) < 3 * sigma / np.sqrt(2 * n_eff)
        lag = int(T / period)
        rho = np.corrcoef(x[:-lag], x[lag:])[0, 1]
        assert abs(rho - np.exp(-1.0)) < 3 / np.sqrt(n_eff)
    short = GaussMarkovCurrent(1.0, 0.5, 0.05, 0.3, T, period, 100.0, seed=3)
    ts = np.linspace(0.0, 99.0, 1987)  # its acceleration is the derivative of its velocity (central differences)
    fd = np.array([(short.velocity(t + 1e-6) - short.velocity(t - 1e-6)) / 2e-6 for t in ts + 1e-6])
    np.testing.assert_allclose(np.array([short.acceleration(t) for t in ts + 1e-6]), fd, atol=1e-6)
    np.testing.assert_allclose(short.velocity(100.0 + 50.0), short.samples[-1], atol=0)  # held past the end
    again = GaussMarkovCurrent(1.0, 0.5, 0.05, 0.3, T, period, 100.0, seed=3)
    other = GaussMarkovCurrent(1.0, 0.5, 0.05, 0.3, T, period, 100.0, seed=4)
    np.testing.assert_array_equal(again.samples, current.samples[:len(again.samples)])
    assert not np.array_equal(other.samples, again.samples)
