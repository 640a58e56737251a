"""CyberShip II's thruster and rudder maps (harness/truth/thrusters.py) against values worked out by hand from the maps
of issue 15 (Skjetne, Smogeli & Fossen 2004), and the allocation matrix against the issue's B."""

from __future__ import annotations

import numpy as np
import pytest

from harness.truth import thrusters
from harness.truth.params import CYBERSHIP2_THRUSTERS as P


def test_propeller_thrust_ahead_astern_and_in_the_dead_band():
    # ahead, n = 20 rev/s, u_r = 0.3 m/s: 3.65034e-3 * 400 - 1.52468e-4 * 20 * 0.3
    assert thrusters.propeller_thrust(20.0, 0.3) == pytest.approx(1.460136 - 0.000914808, abs=1e-12)
    # astern, n = -20: n_l = min(0, 4.55822e-2 * 0.3 / 5.10256e-3) = 0, so the reverse map: -2.041024 - 0.2734932
    assert thrusters.propeller_thrust(-20.0, 0.3) == pytest.approx(-2.041024 - 0.2734932, abs=1e-12)
    # the dead band: n_u = 1.52468e-4 * 0.3 / 3.65034e-3 = 0.012530...; below it, no thrust
    assert thrusters.propeller_thrust(0.012, 0.3) == 0.0 and thrusters.propeller_thrust(0.0126, 0.3) > 0.0
    # going astern through the water (u_r < 0): n_l = 4.55822e-2 * (-0.2) / 5.10256e-3 = -1.78664...
    assert thrusters.propeller_thrust(-1.7, -0.2) == 0.0 and thrusters.propeller_thrust(-1.8, -0.2) < 0.0


def test_the_propeller_map_is_continuous_at_the_edges_of_its_dead_band():
    rng = np.random.default_rng(0)
    for u_r in rng.uniform(-1.0, 1.0, 50):
        n_u = max(0.0, P.Tp_nu * u_r / P.Tp_nn)
        n_l = min(0.0, P.Tm_nu * u_r / P.Tm_nn)
        for edge in (n_u, n_l):
            left, right = thrusters.propeller_thrust([edge - 1e-9, edge + 1e-9], u_r)
            assert abs(left) < 1e-9 and abs(right) < 1e-9


def test_bow_thrust_rudder_inflow_and_lift():
    assert thrusters.bow_thrust(-50.0) == pytest.approx(-1.56822e-4 * 2500, abs=1e-15)
    # inflow behind a propeller of 1 N at u_r = 0.2: 8 / (pi 1000 0.06^2) = 0.707355..., sqrt(0.747355) = 0.864497
    u_rud = thrusters.rudder_inflow(1.0, 0.2)
    expected = 0.2 + 0.5 * (np.sqrt(8.0 / (np.pi * 1000.0 * 0.0036) + 0.04) - 0.2)
    assert u_rud == pytest.approx(expected, abs=1e-15) and u_rud == pytest.approx(0.5322485, abs=1e-6)
    assert thrusters.rudder_inflow(1.0, -0.2) == -0.2  # astern: the water as it comes
    # lift at 0.3 rad and 0.5 m/s ahead: (6.43306 0.3 - 5.83594 0.09) 0.25; astern the other pair, sign of u^2
    assert thrusters.rudder_lift(0.3, 0.5) == pytest.approx((1.929918 - 0.5252346) * 0.25, abs=1e-12)
    assert thrusters.rudder_lift(0.3, -0.5) == pytest.approx(-(0.958719 - 0.2109204) * 0.25, abs=1e-12)
    assert thrusters.rudder_lift(-0.3, 0.5) == -thrusters.rudder_lift(0.3, 0.5)  # odd in delta


def test_the_allocation_matrix_is_the_issues_b():
    B = np.array([[1, 1, 0, 0, 0], [0, 0, 1, 1, 1], [0.078, -0.078, 0.466, -0.549, -0.549]], float)
    np.testing.assert_allclose(thrusters.allocation_matrix(), B, rtol=0, atol=1e-15)
    from tests.reference import issue_forces

    f = thrusters.forces([[20.0, 10.0, 30.0, 0.2, -0.1], [-25.0, 5.0, -40.0, -0.4, 0.5]], [0.3, -0.2])
    assert f.shape == (2, 5)
    np.testing.assert_allclose(f[0], issue_forces([20.0, 10.0, 30.0, 0.2, -0.1], 0.3), rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(f[1], issue_forces([-25.0, 5.0, -40.0, -0.4, 0.5], -0.2), rtol=1e-14, atol=1e-15)
    tau = thrusters.allocation_matrix() @ f[0]
    assert tau[0] == pytest.approx(f[0, 0] + f[0, 1]) and tau[2] == pytest.approx(
        0.078 * (f[0, 0] - f[0, 1]) + 0.466 * f[0, 2] - 0.549 * (f[0, 3] + f[0, 4]))


def test_the_limits_are_the_published_and_the_assumed_ones():
    assert P.n_max == 33.3 and P.delta_max == pytest.approx(np.deg2rad(35.0), abs=1e-15)
    assert thrusters.bow_thrust(P.n3_max) == pytest.approx(1.56822, abs=1e-12)  # the assumed limit's thrust


# --- the thrusters as MuJoCo actuators ------------------------------------------------------------------------------

#: Issue 15's done-when manoeuvre: 30 s of open-loop commands in a 0.15 m/s current across the bow. Forward with both
#: rudders over and the bow thruster (the rudders' slipstream inflow), rudders amidships, full astern (the reverse
#: map, u_r through zero), then astern with the rudders over in astern inflow (the astern lift coefficients).
MANOEUVRE = [(0.0, [25.0, 20.0, 40.0, 0.3, 0.2]), (7.0, [25.0, 20.0, 40.0, 0.0, 0.0]),
             (10.0, [-25.0, -20.0, -60.0, 0.0, 0.0]), (20.0, [-30.0, -30.0, 30.0, 0.4, -0.5])]
CURRENT = {"kind": "constant", "speed": 0.15, "direction": 1.2}


def thruster_scenario(segments=MANOEUVRE, duration=30.0, *, hydrodynamics="native", timestep=0.01, **fleet):
    from harness.scenarios.scenario import parse

    return parse({
        "name": "thruster-manoeuvre", "duration": duration,
        "physics": {"timestep": timestep, "control_period": timestep, "record_period": 0.1,
                    "hydrodynamics": hydrodynamics},
        "fleet": {"initial_eta": [[0.0, 0.0, 0.2]], "initial_nu": [[0.3, 0.0, 0.0]], "actuators": "thrusters", **fleet},
        "current": dict(CURRENT),
        "controller": {"kind": "open_loop", "params": {"segments": [{"start": s, "command": c} for s, c in segments]}},
    })


def test_an_open_loop_thruster_manoeuvre_in_a_current_agrees_with_an_independent_integration():
    """Issue 15's done-when: MuJoCo (RK4, 10 ms, the compiled callbacks) against scipy's DOP853 at 1e-12 of eq. (2) in
    relative velocity with the issue's maps, B and lags written out again (tests/reference.py), to 1e-5 m over 30 s
    (measured: 3.6e-7 m)."""
    from harness.loop.runner import execute
    from tests.reference import integrate_thrusters

    result = execute(thruster_scenario())
    assert result.simulation.hydrodynamics_backend == "native"
    vc = 0.15 * np.array([np.cos(1.2), np.sin(1.2)])
    ref = integrate_thrusters([0.0, 0.0, 0.2], [0.3, 0.0, 0.0], MANOEUVRE, 30.0, current=vc)
    tr = result.trajectory
    assert tr.t[-1] == pytest.approx(30.0)
    assert np.abs(tr.eta[-1, 0] - ref[:3]).max() < 1e-5
    assert np.abs(tr.nu[-1, 0] - ref[3:6]).max() < 1e-6
    assert np.abs(tr.actuator[-1, 0] - ref[6:]).max() < 1e-9  # the lags
    # the manoeuvre went where it says: u_r through zero, astern at the end, the rudders in both inflows
    psi = tr.eta[:, 0, 2]
    u_r = tr.nu[:, 0, 0] - (np.cos(psi) * vc[0] + np.sin(psi) * vc[1])
    assert u_r.max() > 0.3 and u_r[-1] < -0.3
    assert np.abs(tr.thrust[tr.t > 21.0, 0, 3:]).min() > 0.01  # astern lift


def test_the_numpy_thruster_callback_gives_what_the_compiled_one_gives():
    from harness.loop.runner import execute

    segments = [(0.0, [30.0, -10.0, -70.0, 0.5, -0.3])]
    a = execute(thruster_scenario(segments, 1.0, hydrodynamics="numpy"))
    b = execute(thruster_scenario(segments, 1.0, hydrodynamics="native"))
    assert (a.simulation.hydrodynamics_backend, b.simulation.hydrodynamics_backend) == ("numpy", "native")
    np.testing.assert_allclose(a.trajectory.eta, b.trajectory.eta, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.trajectory.thrust, b.trajectory.thrust, rtol=0, atol=1e-12)


def test_commands_are_clamped_to_the_limits_and_lagged_from_rest():
    from harness.loop.runner import execute

    result = execute(thruster_scenario([(0.0, [90.0, -90.0, 500.0, 2.0, -2.0])], 1.0, propeller_time_constant=0.5,
                                       rudder_time_constant=0.1, bow_thruster_limit=80.0))
    tr = result.trajectory
    limits = np.array([33.3, -33.3, 80.0, np.radians(35.0), -np.radians(35.0)])
    lags = np.array([0.5, 0.5, 0.5, 0.1, 0.1])
    np.testing.assert_allclose(tr.actuator[0, 0], 0.0)
    for k in (5, 10):  # x = x_c (1 - exp(-t / T)), RK4 at 10 ms
        np.testing.assert_allclose(tr.actuator[k, 0], limits * (1.0 - np.exp(-tr.t[k] / lags)), rtol=1e-6)
    # commanded directly, the recorded tau is what the actuators give: B f of the recorded forces
    np.testing.assert_allclose(tr.tau[:, 0], tr.thrust[:, 0] @ thrusters.allocation_matrix().T, atol=1e-12)


# --- scenarios, the registry's flag, the closed loop ------------------------------------------------------------------

@pytest.mark.parametrize("change, message", [
    ({"fleet": {"actuators": "tau"}}, 'controller.params.segments[0].command: commands drive thrusters; set fleet.actuators = '
                                      '"thrusters"'),
    ({"physics": {"actuation": "callback"}}, 'physics.actuation: "callback" applies an ideal tau; thrusters are MuJoCo '
                                             'actuators'),
    ({"fleet": {"allocation": "qp"}}, "fleet.allocation"),
    ({"fleet": {"propeller_time_constant": 0.0}}, "fleet.propeller_time_constant"),
    ({"controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "command": [1.0, 2.0, 3.0]}]}}}, "controller.params.segments[0].command: "
                                                                                  "expected 5 finite numbers"),
    ({"controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "command": [1.0] * 5},
                                                                {"start": 1.0, "tau": [1.0, 0.0, 0.0]}]}}},
     "not a mix"),
    ({"controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "command": [1.0] * 5,
                                                                 "tau": [1.0, 0.0, 0.0]}]}}}, "not both"),
])
def test_thruster_input_mistakes_name_their_key(change, message):
    from harness.scenarios.scenario import parse
    from harness.scenarios.schema import ScenarioError

    doc = {"duration": 1.0, "fleet": {"initial_eta": [[0.0, 0.0, 0.0]], "actuators": "thrusters"},
           "physics": {}, "controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "command": [1.0] * 5}]}}}
    for section, values in change.items():
        doc[section] = {**doc[section], **values}
    with pytest.raises(ScenarioError) as info:
        parse(doc)
    assert message in str(info.value)


def test_thruster_fields_are_refused_without_thrusters():
    from harness.scenarios.scenario import parse
    from harness.scenarios.schema import ScenarioError

    with pytest.raises(ScenarioError, match="fleet.allocation"):
        parse({"duration": 1.0, "fleet": {"initial_eta": [[0.0, 0.0, 0.0]], "allocation": "wls"},
               "controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "tau": [1.0, 0.0, 0.0]}]}}})


def test_the_cli_refuses_commands_for_a_fleet_on_ideal_motors_in_one_line(tmp_path):
    import subprocess
    import sys

    bad = tmp_path / "bad.toml"
    bad.write_text('duration = 1.0\n[fleet]\ninitial_eta = [[0.0, 0.0, 0.0]]\n[controller]\nkind = "open_loop"\n'
                   '[controller.params]\nsegments = [{ start = 0.0, command = [10.0, 10.0, 0.0, 0.0, 0.0] }]\n')
    result = subprocess.run([sys.executable, "-m", "harness.cli", "run", str(bad), "--out", str(tmp_path / "r")],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        f'error: {bad}: controller.params.segments[0].command: commands drive thrusters; set fleet.actuators = "thrusters" '
        "(or give tau)"]
    assert not (tmp_path / "r").exists()


class _DirectController:
    commands = "actuators"

    def reset(self, n_vessels, control_period):
        self.n = n_vessels

    def act(self, observations):
        return np.tile([10.0, 10.0, 0.0, 0.0, 0.0], (observations.n, 1))


def direct_controller(context):
    return _DirectController()


def test_the_registry_checks_a_controllers_declared_commands():
    """A controller that declares commands = "actuators" runs on thrusters (its commands bypass the allocation) and is
    refused, by key, on the ideal motors."""
    from harness.loop.controller import make_controller
    from harness.loop.runner import execute
    from harness.scenarios.scenario import parse
    from harness.scenarios.schema import ScenarioError

    def doc(actuators):
        return {"duration": 2.0, "fleet": {"initial_eta": [[0.0, 0.0, 0.0]], "actuators": actuators},
                "controller": {"kind": "python", "factory": "tests.test_thrusters:direct_controller"}}

    with pytest.raises(ScenarioError, match="commands the actuators directly"):
        make_controller(parse(doc("tau")))
    result = execute(parse(doc("thrusters")))
    assert result.fault is None
    np.testing.assert_allclose(result.trajectory.command[:, 0], np.tile([10.0, 10.0, 0.0, 0.0, 0.0], (21, 1)))
    assert result.metrics["thrusters"]["allocated"] == 0 and result.metrics["thrusters"]["allocation_error"] is None
    # and a controller that returns the wrong width is a fault of the run, not a crash
    class Wrong(_DirectController):
        def act(self, observations):
            return np.zeros((observations.n, 3))

    result = execute(parse(doc("thrusters")), Wrong())
    assert result.fault.kind == "controller_output" and "expected (1, 5)" in result.fault.message


def test_a_closed_loop_on_thrusters_reports_its_allocation():
    """The bundled slow line on thrusters, 10 s: the allocation error and saturated fraction in summary.json's
    metrics, the actuators' record in the trajectory, and the claims judged so far hold."""
    from harness.resources import bundled_scenarios
    from harness.loop.runner import execute
    from harness.scenarios.scenario import load

    result = execute(load(bundled_scenarios()["slow_thrusters_current"]).with_duration(10.0))
    m = result.metrics["thrusters"]
    assert m["allocation"] == "wls" and m["allocated"] == 8 * 1001 and m["unconverged"] == 0
    err = m["allocation_error"]
    # this tau is within the ship's reach (docs: median 2.9e-9, max 2.6e-7 over 60 s): met to the regularisation
    assert err["median"] < 1e-7 and err["max"] < 1e-5 and m["saturated_fraction"] < 0.05
    tr = result.trajectory
    assert tr.command.shape == tr.actuator.shape == tr.thrust.shape == (101, 8, 5)
    assert np.all(np.abs(tr.actuator) <= np.array([P.n_max, P.n_max, P.n3_max, P.delta_max, P.delta_max]) + 1e-9)
    assert result.verdicts["no_collision"].passed and result.verdicts["connectivity"].passed


def test_a_thruster_fleet_refuses_tau_and_linearises_with_its_lags():
    """Simulation.apply(tau) is refused on thrusters (FleetEnv allocates); linearise() covers the activations: their
    rows are the lags, d(act_dot)/d(act) = -1/T and d(act_dot)/d(ctrl) = 1/T, and a propeller's actual n moves surge."""
    from harness.truth.physics import Simulation

    sim = Simulation(thruster_scenario([(0.0, [20.0, 20.0, 0.0, 0.0, 0.0])], 1.0, propeller_time_constant=0.4,
                                       rudder_time_constant=0.2))
    try:
        with pytest.raises(RuntimeError, match="thrusters"):
            sim.apply(np.zeros((1, 3)))
        sim.command(np.array([[20.0, 20.0, 10.0, 0.0, 0.0]]))  # rudders amidships: no lift to depend on n
        sim.step(50)
        A, B = sim.linearise()
        nv, na = sim.model.nv, sim.model.na
        assert A.shape == (2 * nv + na, 2 * nv + na) and B.shape == (2 * nv + na, 5)
        lags = np.array([0.4, 0.4, 0.4, 0.2, 0.2])
        np.testing.assert_allclose(np.diag(A[2 * nv:, 2 * nv:]), -1.0 / lags, rtol=1e-6)
        np.testing.assert_allclose(np.diag(B[2 * nv:]), 1.0 / lags, rtol=1e-6)
        # d(eta_ddot)/d(n1) = R(psi) M^-1 [1, 0, 0.078] dT/dn1, dT/dn = 2 Tp_nn n - Tp_nu u_r (the forward branch)
        from harness.truth.params import CYBERSHIP2
        from tests.reference import rotation

        n1, u_r, psi = sim.actuator_state()[0, 0], sim.relative_surge()[0], sim.eta()[0, 2]
        dT = 2 * P.Tp_nn * n1 - P.Tp_nu * u_r
        expected = rotation(psi) @ np.linalg.solve(CYBERSHIP2.mass_matrix, [1.0, 0.0, 0.078]) * dT
        np.testing.assert_allclose(A[nv:nv + 3, 2 * nv], expected, rtol=1e-5, atol=1e-9)
    finally:
        sim.close()


def test_a_campaign_run_folder_keeps_the_thrusters_record(tmp_path):
    from types import SimpleNamespace

    from harness.campaigns.engine import _save_run
    from harness.loop.runner import execute

    result = execute(thruster_scenario([(0.0, [20.0, 20.0, 0.0, 0.0, 0.0])], 0.5))
    _save_run(tmp_path, SimpleNamespace(id="r1", text="name = 'x'\n"),
              {"summary": result.summary(), "trajectory": result.trajectory.arrays()})
    with np.load(tmp_path / "runs" / "r1" / "trajectory.npz") as npz:
        assert {"command", "actuator", "thrust"} <= set(npz.files)
        np.testing.assert_array_equal(npz["actuator"], result.trajectory.actuator)


def test_the_compiled_maps_are_the_numpy_ones():
    """harness.truth.thrusters_compiled.forces (what the recorded thrust and the native callback use) against the numpy
    reference over every branch: ahead, astern, the dead band, both inflows."""
    from harness.truth.thrusters_compiled import forces

    rng = np.random.default_rng(9)
    actual = rng.uniform(-1.0, 1.0, (2000, 5)) * np.array([P.n_max, P.n_max, P.n3_max, P.delta_max, P.delta_max])
    actual[:200, :2] = rng.uniform(-2.0, 0.2, (200, 2))  # near and in the dead band
    u_r = rng.uniform(-0.8, 1.2, 2000)
    np.testing.assert_allclose(forces(actual, u_r, thrusters.numbers(P), np.empty((2000, 5))),
                               thrusters.forces(actual, u_r), rtol=1e-13, atol=1e-15)


def test_the_thrusters_move_the_fleet_as_mujocos_site_actuators_would():
    """Issue 27's Deliver 2: the thrusters' forces, applied by the hydrodynamics callback as R(psi) B f (the actuators
    only hold the lags), against the same fleet with each thruster a MuJoCo site transmission along its direction,
    its force from MuJoCo's user-bias callback (the model before issue 27; here written again: the model's own
    sites, MuJoCo's own site Jacobians for the moments). Two vessels with different commands, ahead and astern, in a
    current, 10 s at 10 ms: the same motion to 1e-9 m (measured: 3e-15 m)."""
    import mujoco

    from harness.truth import hydrodynamics
    from harness.truth.fleet import THRUSTERS, fleet_spec
    from harness.truth.physics import Simulation, thruster_parameters, truth_parameters
    from tests.reference import issue_forces

    eta0, nu0 = [[0.0, 0.0, 0.2], [0.0, 3.0, -0.4]], [[0.3, 0.0, 0.0], [-0.1, 0.05, 0.1]]
    ours = Simulation(thruster_scenario(MANOEUVRE, 10.0, initial_eta=eta0, initial_nu=nu0))  # commanded below
    numpy_scenario = thruster_scenario(MANOEUVRE, 10.0, hydrodynamics="numpy", initial_eta=eta0, initial_nu=nu0)
    spec = fleet_spec(eta0, nu0, truth_parameters(numpy_scenario), timestep=0.01, integrator="RK4",
                      thrusters=thruster_parameters(numpy_scenario))
    for actuator in spec.actuators:  # each thruster a site transmission along its direction, its force the user bias
        k = THRUSTERS.index(actuator.name.split("/")[1])
        actuator.trntype, actuator.target = mujoco.mjtTrn.mjTRN_SITE, actuator.name  # its own site
        actuator.gear = [*P.directions[k], 0.0, 0.0, 0.0, 0.0]
        actuator.biastype = mujoco.mjtBias.mjBIAS_USER
    site = Simulation(numpy_scenario, model=spec.compile())
    assert (ours.hydrodynamics_backend, site.hydrodynamics_backend) == ("native", "numpy")
    m = site.model
    site.hydrodynamics.thruster_forces = None  # the passive callback applies eq. (2) alone
    acts = m.actuator_actadr[site.index.thruster]
    psi_q, dof = site.index.qpos[:, 2], site.index.dof
    vc = 0.15 * np.array([np.cos(1.2), np.sin(1.2)])
    vessel_of = {int(a): (i, k) for i, row in enumerate(site.index.thruster) for k, a in enumerate(row)}

    def bias(m_, d, a):
        i, k = vessel_of[int(a)]
        psi = d.qpos[psi_q[i]]
        u_r = np.cos(psi) * (d.qvel[dof[i, 0]] - vc[0]) + np.sin(psi) * (d.qvel[dof[i, 1]] - vc[1])
        return float(issue_forces(d.act[acts[i]], u_r)[k])  # the maps as issue 15 gives them

    commands = [(0.0, [[25.0, 20.0, 40.0, 0.3, 0.2], [-20.0, -25.0, -50.0, -0.4, 0.1]]),
                (5.0, [[-30.0, -30.0, 30.0, 0.4, -0.5], [30.0, 10.0, 60.0, 0.2, 0.3]])]
    worst = 0.0
    try:
        previous = mujoco.get_mjcb_act_bias()
        for step in range(1000):
            command = np.array([c for t, c in commands if t <= step * 0.01][-1])
            ours.command(command)
            site.command(command)
            ours.step()
            mujoco.set_mjcb_act_bias(bias)
            try:
                with hydrodynamics.installed():
                    mujoco.mj_step(m, site.data)
            finally:
                mujoco.set_mjcb_act_bias(previous)
            if step % 10 == 9:
                worst = max(worst, np.abs(ours.eta() - site.eta()).max())
        assert np.abs(site.actuator_state()).max() > 20.0 and np.abs(site.nu()).max() > 0.2  # it went somewhere
        assert np.abs(site.data.actuator_force).max() > 0.1 and not ours.data.actuator_force.any()
        print(f"largest |eta difference| over 10 s: {worst:.3g} m")
        assert worst < 1e-9, worst
    finally:
        ours.close()
        site.close()
