"""The compiled MJCF is the parameter table: mass, inertia, geometry, names, actuators and the added mass."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from harness.truth import hydrodynamics, physics
from harness.truth.fleet import FLEET_FILE, PAPER_INITIAL_ETA, VESSEL_FILE, FleetIndex, generated_models
from harness.truth.params import CYBERSHIP2 as P
from harness.resources import models_dir
from tests.reference import matrices, rotation, single_vessel_scenario


@pytest.fixture(scope="module")
def fleet_model():
    return mujoco.MjModel.from_xml_path(str(models_dir() / FLEET_FILE))


@pytest.mark.parametrize("name", [VESSEL_FILE, FLEET_FILE])
def test_committed_model_files_are_what_the_builder_writes_today(name):
    committed = (models_dir() / name).read_text()
    assert committed == generated_models()[name], f"models/{name} is stale: run 'cybership-harness models --write'"


def test_the_generated_fleet_has_no_empty_default_classes_and_compiles_to_the_same_model(tmp_path):
    """PyMJCF leaves an empty <default class="vessel_k/"/> per attached vessel; the generated text drops them, and
    the compiled model is byte for byte the one PyMJCF's own text gives."""
    from harness.truth.fleet import build_fleet, fleet_text

    arena = build_fleet(PAPER_INITIAL_ETA)
    raw = arena.to_xml_string(precision=17)
    assert raw.count("<default class=") == 9  # what is being removed: "/" and one per vessel
    text = fleet_text(arena)
    assert "<default" not in text and "class=" not in text
    assert "<default" not in (models_dir() / FLEET_FILE).read_text()

    def mjb(xml: str) -> bytes:
        path = tmp_path / "m.mjb"
        mujoco.mj_saveModel(mujoco.MjModel.from_xml_string(xml), str(path), None)
        return path.read_bytes()

    assert mjb(text) == mjb(raw)


@pytest.mark.parametrize("case", ["paper", "moving_no_motors_euler", "other_vessel"])
def test_the_mjspec_fleet_a_run_compiles_is_the_pymjcf_fleet_byte_for_byte(tmp_path, case):
    """harness.truth.fleet.fleet_spec (what a run compiles) against build_fleet (what writes the generated files): the
    same model, compared as MuJoCo's binary model files, names and keyframe included."""
    import dataclasses

    from harness.truth.fleet import build_fleet, fleet_spec, fleet_text
    from harness.truth.params import CYBERSHIP2

    rng = np.random.default_rng(2)
    eta = np.array(PAPER_INITIAL_ETA, float)
    kw, nu, params = {}, None, CYBERSHIP2
    if case == "moving_no_motors_euler":
        eta = np.c_[rng.uniform(-20, 20, (5, 2)), rng.uniform(-3, 3, 5)]
        nu = rng.normal(size=(5, 3))
        kw = {"timestep": 0.004, "integrator": "Euler", "actuators": False}
    elif case == "other_vessel":
        params = dataclasses.replace(CYBERSHIP2, m=30.0, x_g=0.05)

    def mjb(model) -> bytes:
        path = tmp_path / "m.mjb"
        mujoco.mj_saveModel(model, str(path), None)
        return path.read_bytes()

    reference = mujoco.MjModel.from_xml_string(fleet_text(build_fleet(eta, nu, params, **kw)))
    model = fleet_spec(eta, nu, params, **kw).compile()
    assert model.nbody == reference.nbody and model.nu == reference.nu
    assert mjb(model) == mjb(reference)
    if case == "paper":
        assert mjb(model) == mjb(mujoco.MjModel.from_xml_path(str(models_dir() / FLEET_FILE)))


_ORIENTED_VESSEL = """<mujoco model="oriented"><compiler angle="radian"/><worldbody>
  <body name="hull" simple="false" euler="0 0 0.3">
    <joint name="x" type="slide" axis="1 0 0"/><joint name="y" type="slide" axis="0 1 0"/>
    <joint name="yaw" type="hinge" axis="0 0 1" damping="0.5"/>
    <inertial pos="0.05 0 0" mass="20" diaginertia="1.5 1.5 1.5"/>
    <geom name="hull" type="box" size="0.6 0.15 0.05" euler="0 0 0.2" friction="0.5 0.01 0.001"/>
    <site name="co" zaxis="1 0 0"/><site name="ref" pos="0.1 0 0" axisangle="0 0 1 0.4"/>
  </body></worldbody>
  <actuator><motor name="tau_X" site="co" gear="1 0 0 0 0 0"/><motor name="tau_Y" site="co" refsite="ref" gear="0 1 0 0 0 0"/>
  <motor name="tau_N" site="co" gear="0 0 0 0 0 1"/></actuator></mujoco>"""


def test_the_mjspec_fleet_copies_orientations_references_and_joint_options_as_pymjcf_does(tmp_path):
    """Euler, zaxis and axis-angle orientations, a refsite and a joint's damping survive the copy (byte for byte)."""
    from harness.truth.fleet import build_fleet, fleet_spec, fleet_text

    def mjb(model) -> bytes:
        path = tmp_path / "m.mjb"
        mujoco.mj_saveModel(model, str(path), None)
        return path.read_bytes()

    eta = np.array(PAPER_INITIAL_ETA[:3], float)
    reference = mujoco.MjModel.from_xml_string(fleet_text(build_fleet(eta, vessel_source=_ORIENTED_VESSEL)))
    model = fleet_spec(eta, vessel_source=_ORIENTED_VESSEL).compile()
    assert np.abs(model.geom_quat[:, 3]).max() > 0.09  # the euler rotation is there
    assert mjb(model) == mjb(reference)


def test_the_mjspec_fleet_refuses_vessel_elements_it_would_not_copy():
    from harness.truth.fleet import fleet_spec

    extra = _ORIENTED_VESSEL.replace("<worldbody>", '<worldbody><geom name="buoy" type="sphere" size="0.1"/>')
    with pytest.raises(ValueError, match="worldbody geoms"):
        fleet_spec(PAPER_INITIAL_ETA[:2], vessel_source=extra)
    degrees = _ORIENTED_VESSEL.replace('<compiler angle="radian"/>', '<compiler angle="degree"/>')
    with pytest.raises(ValueError, match="degrees"):
        fleet_spec(PAPER_INITIAL_ETA[:2], vessel_source=degrees)


def test_compiled_mass_and_inertia_equal_the_parameter_table(fleet_model):
    index = FleetIndex.from_model(fleet_model)
    assert index.n == len(PAPER_INITIAL_ETA) == 8
    for body in index.body:
        assert fleet_model.body_mass[body] == P.m
        np.testing.assert_array_equal(fleet_model.body_ipos[body], [P.x_g, 0.0, 0.0])
        np.testing.assert_array_equal(fleet_model.body_iquat[body], [1.0, 0.0, 0.0, 0.0])
        assert fleet_model.body_inertia[body][2] == pytest.approx(P.I_z - P.m * P.x_g**2, rel=1e-15)
    for geom in index.geom:
        np.testing.assert_allclose(fleet_model.geom_size[geom][:2], [P.length / 2, P.beam / 2], rtol=1e-15)


def test_rigid_body_mass_matrix_is_m_rb_of_eq_2_rotated(fleet_model):
    """Without the callback, MuJoCo's mass matrix of a vessel is R M_RB R^T (mass m at x_g, I_z about CO)."""
    data = mujoco.MjData(fleet_model)
    index = FleetIndex.from_model(fleet_model)
    rng = np.random.default_rng(0)
    data.qpos[index.qpos[:, 2]] = rng.uniform(-np.pi, np.pi, index.n)
    mujoco.mj_forward(fleet_model, data)  # no callback installed here
    full = np.zeros((fleet_model.nv, fleet_model.nv))
    mujoco.mj_fullM(fleet_model, data, full)
    M_RB = np.array([[P.m, 0, 0], [0, P.m, P.m * P.x_g], [0, P.m * P.x_g, P.I_z]])  # Fossen (2011), eq. (3.44)
    for i in range(index.n):
        R = rotation(data.qpos[index.qpos[i, 2]])
        block = full[np.ix_(index.dof[i], index.dof[i])]
        np.testing.assert_allclose(block, R @ M_RB @ R.T, rtol=0, atol=1e-12)


def test_every_element_is_named(fleet_model):
    kinds = {
        "body": (fleet_model.nbody, mujoco.mjtObj.mjOBJ_BODY, 1),  # the world body is unnamed
        "joint": (fleet_model.njnt, mujoco.mjtObj.mjOBJ_JOINT, 0),
        "geom": (fleet_model.ngeom, mujoco.mjtObj.mjOBJ_GEOM, 0),
        "site": (fleet_model.nsite, mujoco.mjtObj.mjOBJ_SITE, 0),
        "actuator": (fleet_model.nu, mujoco.mjtObj.mjOBJ_ACTUATOR, 0),
        "key": (fleet_model.nkey, mujoco.mjtObj.mjOBJ_KEY, 0),
    }
    for kind, (count, obj, first) in kinds.items():
        for i in range(first, count):
            assert mujoco.mj_id2name(fleet_model, obj, i), f"{kind} {i} has no name"


def test_keyframe_initial_holds_the_papers_section_iv_poses(fleet_model):
    key = mujoco.mj_name2id(fleet_model, mujoco.mjtObj.mjOBJ_KEY, "initial")
    index = FleetIndex.from_model(fleet_model)
    np.testing.assert_array_equal(fleet_model.key_qpos[key][index.qpos], np.array(PAPER_INITIAL_ETA))


@given(psi=st.floats(-6.28, 6.28), tau=st.lists(st.floats(-5, 5), min_size=3, max_size=3))
@settings(max_examples=30, deadline=None)
def test_actuators_apply_body_frame_tau(psi, tau):
    """ctrl = [X, Y, N] in the body frame becomes the generalised force R(psi) tau on (x, y, yaw), eq. (1)-(2)."""
    sim = _one_vessel(psi)
    sim.apply(np.array([tau]))
    mujoco.mj_forward(sim.model, sim.data)
    np.testing.assert_allclose(sim.data.qfrc_actuator[sim.index.dof[0]], rotation(psi) @ tau, rtol=0, atol=1e-12)
    sim.close()


state = st.tuples(st.floats(-3, 3), st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.floats(-1, 1), st.floats(-6.28, 6.28))  # |psi| <= 2 pi: beyond is refused


@given(state=state, tau=st.lists(st.floats(-5, 5), min_size=3, max_size=3), d=st.lists(st.floats(-2, 2), min_size=3, max_size=3))
@settings(max_examples=40, deadline=None)
def test_acceleration_solves_the_full_eq_2_in_the_same_step(state, tau, d):
    """With the callback, MuJoCo's mass matrix is R M R^T exactly and qacc gives nu_dot = M^-1 (tau - C nu - D nu + R^T d).

    This is the exact added mass: the acceleration of the current step, not a lagged one.
    """
    u, v, r, _, psi = state
    nu = np.array([u, v, r])
    sim = _one_vessel(psi, nu, disturbance=list(d))
    sim.apply(np.array([tau]))
    sim.forward()
    M, C, D = matrices(P, nu)
    R = rotation(psi)
    full = np.zeros((3, 3))
    mujoco.mj_fullM(sim.model, sim.data, full)
    np.testing.assert_allclose(full, R @ M @ R.T, rtol=1e-14, atol=1e-12)
    nu_dot_expected = np.linalg.solve(M, np.asarray(tau) - C @ nu - D @ nu + R.T @ np.asarray(d))
    # nu = R^T qdot  =>  nu_dot = R^T qacc - S(r) nu, with S(r) nu = [-r v, r u, 0].
    nu_dot = R.T @ sim.data.qacc - np.array([-r * v, r * u, 0.0])
    np.testing.assert_allclose(nu_dot, nu_dot_expected, rtol=1e-10, atol=1e-10)
    sim.close()


def test_the_callback_touches_only_registered_simulations():
    """A model stepped outside the harness's registry gets no hydrodynamics, even while the dispatcher is installed."""
    sim = _one_vessel(0.0, np.array([0.5, 0.0, 0.0]))
    plain = mujoco.MjData(sim.model)
    plain.qvel[:] = sim.data.qvel
    with hydrodynamics.installed():
        mujoco.mj_forward(sim.model, plain)
        mujoco.mj_forward(sim.model, sim.data)
    assert np.all(plain.qfrc_passive == 0.0)
    assert sim.data.qfrc_passive[sim.index.dof[0][0]] < 0.0  # surge damping
    assert mujoco.get_mjcb_passive() is None  # removed after the block, so models compile again
    sim.close()


def _one_vessel(psi, nu=(0.0, 0.0, 0.0), disturbance=None):
    dist = {"kind": "constant", "force": disturbance} if disturbance is not None else None
    scenario = single_vessel_scenario((0.0, 0.0, psi), tuple(nu), [(0.0, (0.0, 0.0, 0.0))], 1.0, disturbance=dist)
    return physics.Simulation(scenario)


def test_models_readme_gives_the_parameter_table_as_it_is():
    from harness.truth.params import parameter_markdown

    text = (models_dir() / "README.md").read_text() if (models_dir() / "README.md").exists() else ""
    assert parameter_markdown() in text, "models/README.md's table is stale: paste harness.truth.params.parameter_markdown()"


@pytest.mark.parametrize("backend", ["native", "numpy"])
def test_the_callback_sets_the_mass_matrix_so_a_second_call_changes_nothing(backend):
    """MuJoCo may run the velocity stage again without the position stage (mjd_transitionFD does): the vessel's block
    of d.M must still be R M R^T, not R (M + M_A) R^T."""
    import dataclasses

    sim = _one_vessel(0.7, (0.4, -0.1, 0.2))
    if backend == "numpy":
        scenario = dataclasses.replace(sim.scenario, physics=dataclasses.replace(sim.scenario.physics, hydrodynamics="numpy"))
        sim.close()
        sim = physics.Simulation(scenario)
    assert sim.hydrodynamics_backend == backend
    m, d = sim.model, sim.data
    with hydrodynamics.installed(sim._native):
        mujoco.mj_forward(m, d)
        once = d.M.copy()
        mujoco.mj_fwdVelocity(m, d)  # the callback again, on the same positions
        mujoco.mj_fwdVelocity(m, d)
    np.testing.assert_array_equal(d.M, once)
    full = np.zeros((3, 3))
    mujoco.mj_fullM(m, d, full)
    R = rotation(0.7)
    np.testing.assert_allclose(full, R @ P.mass_matrix @ R.T, rtol=1e-14, atol=1e-12)
    sim.close()


@pytest.mark.parametrize("option, value, message", [
    ("disableflags", int(mujoco.mjtDisableBit.mjDSBL_SPRING) | int(mujoco.mjtDisableBit.mjDSBL_DAMPER),
     "springs and dampers are both disabled"),
    ("solver", int(mujoco.mjtSolver.mjSOL_PGS), "the PGS solver"),
    ("noslip_iterations", 5, "noslip_iterations = 5"),
])
def test_options_under_which_the_hydrodynamics_would_not_hold_are_refused(option, value, message):
    """With springs and dampers disabled MuJoCo never calls the passive callback (checked here too); PGS and noslip
    act on the rigid-body inertia. Each is refused with its reason."""
    scenario = single_vessel_scenario((0.0, 0.0, 0.0), (0.5, 0.0, 0.0), [(0.0, (0.0, 0.0, 0.0))], 1.0)
    model = physics.compile_model(scenario)
    setattr(model.opt, option, value)
    with pytest.raises(ValueError, match=message):
        physics.Simulation(scenario, model=model)
    if option == "disableflags":  # the hazard itself: the callback is not called
        calls = []
        data = mujoco.MjData(model)
        mujoco.set_mjcb_passive(lambda m, d: calls.append(1))
        try:
            mujoco.mj_step(model, data)
        finally:
            mujoco.set_mjcb_passive(None)
        assert calls == []
