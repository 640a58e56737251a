"""The native hydrodynamics callback gives the numpy path's trajectory, and the harness falls back when it cannot."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from harness.truth import native, physics
from harness.loop import runner
from tests.reference import single_vessel_scenario

DISTURBANCES = {
    "none": None,
    "constant": {"kind": "constant", "force": [0.5, -0.2, 0.05]},
    "sinusoidal": {"kind": "sinusoidal", "components": [{"amplitude": [0.6, -0.4, 0.05], "omega": 0.7, "phase": [0, 0.5, 1]}]},
    "gauss_markov": {"kind": "gauss_markov", "sigma": [0.5, 0.5, 0.05], "time_constant": 3.0, "period": 0.1},
}


def _with_backend(scenario, backend):
    return dataclasses.replace(scenario, physics=dataclasses.replace(scenario.physics, hydrodynamics=backend))


@pytest.mark.parametrize("kind", DISTURBANCES)
def test_native_and_numpy_paths_give_the_same_trajectory(kind):
    scenario = single_vessel_scenario((1.0, -2.0, 0.8), (0.3, -0.1, 0.1), [(0.0, (1.5, 0.2, 0.1)), (5.0, (2.0, -0.5, -0.2))],
                                      10.0, disturbance=DISTURBANCES[kind])
    trajectories = {}
    for backend in ("native", "numpy"):
        traj, sim = runner.run(_with_backend(scenario, backend))
        assert sim.hydrodynamics_backend == backend
        trajectories[backend] = traj
    for key in ("eta", "nu"):
        np.testing.assert_allclose(trajectories["native"].arrays()[key], trajectories["numpy"].arrays()[key], rtol=0, atol=1e-12)


def test_a_fleet_interleaved_with_a_numpy_simulation_matches_each_alone():
    """Native and numpy simulations stepped in turn in one process each get their own hydrodynamics."""
    a = _with_backend(single_vessel_scenario((0, 0, 0), (0, 0, 0), [(0.0, (2.0, 0.5, 0.3))], 2.0), "native")
    b = _with_backend(single_vessel_scenario((3, 1, 1.0), (0.4, 0.1, -0.1), [(0.0, (-1.0, 0.2, -0.2))], 2.0), "numpy")
    alone = [runner.run(s)[0].eta for s in (a, b)]
    sims = [physics.Simulation(s) for s in (a, b)]
    for sim, s in zip(sims, (a, b)):
        sim.apply(np.array([s.controller.params["segments"][0][1]]))
    for _ in range(200):
        for sim in sims:
            sim.step(1)
    for sim, ref in zip(sims, alone):
        np.testing.assert_allclose(sim.eta(), ref[-1], rtol=0, atol=1e-12)
        sim.close()


def test_the_harness_falls_back_to_numpy_when_a_check_fails(monkeypatch):
    monkeypatch.setattr(native, "_time_offset", None)
    monkeypatch.setattr(native, "_find_time_offset", lambda data: None)  # as if mjData.time could not be located
    traj, sim = runner.run(single_vessel_scenario((0, 0, 0), (0, 0, 0), [(0.0, (2.0, 0.0, 0.0))], 1.0))
    assert sim.hydrodynamics_backend == "numpy" and traj.nu[-1, 0, 0] > 0


def test_the_time_offset_is_found_and_verified():
    import mujoco

    sim = physics.Simulation(single_vessel_scenario((0, 0, 0), (0, 0, 0), [(0.0, (0.0, 0.0, 0.0))], 1.0))
    offset = native._find_time_offset(sim.data)
    assert offset is not None and offset % 8 == 0
    sim.data.time = 42.125
    import ctypes
    import struct

    assert struct.unpack("<d", ctypes.string_at(sim.data._address + offset, 8))[0] == 42.125
    mujoco.mj_step(sim.model, sim.data)  # no callback installed here: a bare step advances time
    assert struct.unpack("<d", ctypes.string_at(sim.data._address + offset, 8))[0] == sim.data.time
    sim.close()


@pytest.mark.parametrize("backend", ["native", "numpy"])
def test_tau_applied_in_the_callback_equals_the_site_transmission_motors(backend):
    """actuation = "callback" (no motors; R(psi) tau added in the passive callback) moves the vessels exactly as the
    MJCF motors do."""
    base = _with_backend(single_vessel_scenario((1.0, -2.0, 0.8), (0.3, -0.1, 0.1),
                                                [(0.0, (1.5, 0.2, 0.1)), (5.0, (2.0, -0.5, -0.3))], 10.0,
                                                disturbance=DISTURBANCES["sinusoidal"]), backend)
    callback = dataclasses.replace(base, physics=dataclasses.replace(base.physics, actuation="callback"))
    a, sim_a = runner.run(base)
    b, sim_b = runner.run(callback)
    assert sim_a.model.nu == 3 and sim_b.model.nu == 0 and sim_b.hydrodynamics_backend == backend
    np.testing.assert_allclose(b.eta, a.eta, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.nu, a.nu, rtol=0, atol=1e-12)


def test_both_paths_log_the_same_contacts_at_every_stage():
    """A head-on bump of two hulls: the native callback reads mjData's contacts through the offsets it located, the
    numpy one through the bindings; the logs (time, geoms, dist of every contact at every RK4 stage) are the same."""
    import math

    from harness.scenarios.scenario import parse

    doc = {"name": "bump", "duration": 10.0, "physics": {"timestep": 0.01},
           "fleet": {"initial_eta": [[0.0, 0.0, 0.0], [5.0, 0.0, math.pi]]},
           "controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "tau": [2.0, 0.0, 0.0]}]}}}
    logs = {}
    for backend in ("native", "numpy"):
        sim = physics.Simulation(_with_backend(parse(doc), backend))
        assert sim.hydrodynamics_backend == backend
        sim.apply(np.tile([2.0, 0.0, 0.0], (2, 1)))
        rows = []
        for _ in range(1000):
            sim.step(1)
            rows.append(sim.take_contacts())
        logs[backend] = np.vstack(rows)
        sim.close()
    assert len(logs["native"]) > 20  # the bump was logged
    np.testing.assert_allclose(logs["native"], logs["numpy"], rtol=0, atol=1e-12)
    times = np.unique(logs["native"][:, 0])
    assert np.any(np.isclose((times / 0.005) % 2, 1.0))  # half-step stage times: every RK4 stage is seen


def test_a_cached_callback_compiled_for_another_registry_layout_is_refused(monkeypatch):
    """numba freezes the registry's layout into its cache and sees changes only to native_kernel.py itself: a layout
    changed elsewhere must send the run down the numpy path, not read the registry with the old offsets."""
    from harness.truth import native, native_kernel, native_layout

    assert native_kernel.compiled_layout() == native_layout.LAYOUT_ID  # today's cache is today's layout
    monkeypatch.setattr(native, "LAYOUT_ID", native_layout.LAYOUT_ID + 1)  # as if a slot had been declared since
    monkeypatch.setattr(native_kernel.passive._cache, "flush", lambda: None, raising=False)  # keep the real cache
    monkeypatch.setattr(native_kernel.apply._cache, "flush", lambda: None, raising=False)
    monkeypatch.setattr(native_kernel.compiled_layout._cache, "flush", lambda: None, raising=False)
    monkeypatch.setattr(native, "_compiled", None)
    with pytest.raises(RuntimeError, match="layout"):
        native._build()
