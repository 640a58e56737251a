"""The rerun recording holds the run: read back, its series equal the run's arrays; it verifies; it has a blueprint."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from harness.loop import runner
from harness.outputs.recording import Recorder, hull_outline
from harness.resources import bundled_scenarios
from harness.scenarios.scenario import parse
from harness.scenarios.target import target_of


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    doc = tomllib.loads(bundled_scenarios()["paper_2014"].read_text())
    doc["duration"] = 12.0
    doc["physics"]["timestep"] = 0.01
    doc.setdefault("verdicts", {}).update(settle_time=4.0, growth_window=4.0, region_window=4.0)  # all judged in 12 s
    scenario = parse(doc)
    path = tmp_path_factory.mktemp("rec") / "recording.rrd"
    recorder = Recorder(path, helper=True)  # as `run` writes it: by a helper process (the others here: in process)
    assert recorder.helper is not None
    result = runner.execute(scenario, recorder=recorder)
    recorder.close()
    assert recorder.helper_failed is None and path.exists()
    return scenario, result, path


def _columns(path: Path, entity: str) -> tuple[np.ndarray, list]:
    """(sim_time in s, data rows) of the temporal chunks of one entity."""
    times, rows = [], []
    for chunk in RrdReader(path).stream().to_chunks():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        data = [n for n in batch.schema.names if batch.schema.field(n).metadata.get(b"rerun:kind") == b"data"]
        times.append(batch.column("sim_time").cast("int64").to_numpy() / 1e9)
        rows += batch.column(data[0]).to_pylist()
    order = np.argsort(np.concatenate(times))
    return np.concatenate(times)[order], [rows[k] for k in order]


def _smooth_v1(eta, eta_d, links, r0, L=1.255, r=2.0, R=3.0, delta=0.5):
    """V1 of the smooth potentials with the default gains, written out from their definitions with plain loops: a
    reference apart from controllers/potentials.py. P_i0 = (1/2) e^3 / (e + delta) outside the region (e the distance
    beyond r0) + (1 - cos(psi - psi_d)); P_ij = (ln((r^2 - L^2) / (d^2 - L^2)))^3 within r; Q_ij = (ln(R^2 /
    (R^2 - d^2)))^2 on the initial links; V1 = sum P_i0 + 2 sum P_ij + 2 sum Q_ij (ordered sums)."""
    v1 = 0.0
    n = len(eta)
    for i in range(n):
        e = math.hypot(eta[i, 0] - eta_d[0], eta[i, 1] - eta_d[1]) - r0
        v1 += (0.5 * e**3 / (e + delta) if e > 0 else 0.0) + (1.0 - math.cos(eta[i, 2] - eta_d[2]))
        for j in range(i + 1, n):
            d2 = (eta[i, 0] - eta[j, 0]) ** 2 + (eta[i, 1] - eta[j, 1]) ** 2
            if d2 <= r * r:
                v1 += 2.0 * math.log((r * r - L * L) / (d2 - L * L)) ** 3
    for i, j in links:
        d2 = (eta[i, 0] - eta[j, 0]) ** 2 + (eta[i, 1] - eta[j, 1]) ** 2
        v1 += 2.0 * math.log(R * R / (R * R - d2)) ** 2
    return v1


def test_logged_series_equal_the_runs_arrays(recorded):
    scenario, result, path = recorded
    traj = result.trajectory
    t, tau_x = _columns(path, "/tau/3/X")
    np.testing.assert_allclose(t, traj.t, atol=1e-9)  # the duration timeline is quantised to 1 ns
    np.testing.assert_array_equal(np.array(tau_x)[:, 0], traj.tau[:, 2, 0])
    # the controller's own V1, as it reported it, against the reference written out above
    target = target_of(scenario)
    q = scenario.fleet.initial_eta
    links = [(i, j) for i in range(8) for j in range(i + 1, 8) if math.dist(q[i, :2], q[j, :2]) <= 3.0]  # eq. (5)
    assert len(links) == 9
    v1 = [_smooth_v1(traj.eta[k], target.state(tk).eta_d, links, r0=5.0) for k, tk in enumerate(traj.t)]
    _, logged_v1 = _columns(path, "/controller/potentials/V1")
    np.testing.assert_allclose(np.array(logged_v1)[:, 0], v1, rtol=1e-9)
    _, p80 = _columns(path, "/controller/potentials/P_i0/8")
    assert np.array(p80)[0, 0] > 0  # vessel 8 starts outside the region


def test_the_recorded_margins_are_the_judges_and_end_at_the_summarys(recorded):
    scenario, result, path = recorded
    summary = result.summary()["verdicts"]
    assert set(summary) == {"no_collision", "connectivity", "region_tracking", "bounded"}
    for name, verdict in summary.items():
        t, margins = _columns(path, f"/verdicts/{name}")
        assert np.array(margins)[-1, 0] == verdict["margin"], name  # exactly: one implementation of each margin
        assert t[-1] == pytest.approx(result.trajectory.t[-1], abs=1e-9)
    t, region = _columns(path, "/verdicts/region_tracking")
    # none before it applies: a settled window of region_window from settle_time
    assert t[0] == pytest.approx(scenario.verdicts["settle_time"] + scenario.verdicts["region_window"], abs=1e-9)


def _component(path: Path, entity: str, component: str, static: bool = False) -> tuple[np.ndarray, list]:
    """(sim_time in s, rows) of one component (a column name ending in ``component``) of one entity."""
    times, rows = [], []
    for chunk in RrdReader(path).stream().to_chunks():
        if chunk.entity_path != entity or chunk.is_static != static:
            continue
        batch = chunk.to_record_batch()
        names = [n for n in batch.schema.names if n.endswith(component)]
        if not names:
            continue
        times.append(batch.column("sim_time").cast("int64").to_numpy() / 1e9 if not static else np.zeros(batch.num_rows))
        rows += batch.column(names[0]).to_pylist()
    order = np.argsort(np.concatenate(times), kind="stable")
    return np.concatenate(times)[order], [rows[k] for k in order]


def test_hull_outlines_are_posed_at_eta(recorded):
    """The static outline, moved by the sample's transform (rotation psi about z, then the translation to (x, y)),
    is the hull posed at eta at every sample, as the viewer draws it."""
    scenario, result, path = recorded
    traj = result.trajectory
    _, strips = _component(path, "/map/vessels/2/hull", "strips", static=True)
    outline = np.array(strips[0][0])
    np.testing.assert_allclose(outline, hull_outline(1.255, 0.29), atol=1e-6)
    t, translation = _component(path, "/map/vessels/2/hull", "translation")
    _, quaternion = _component(path, "/map/vessels/2/hull", "quaternion")
    np.testing.assert_allclose(t, traj.t, atol=1e-9)
    for k in (0, len(traj.t) // 2, len(traj.t) - 1):
        x, y, psi = traj.eta[k, 1]
        qx, qy, qz, qw = np.array(quaternion[k]).ravel()
        angle = 2.0 * math.atan2(qz, qw)  # a rotation about z
        assert abs(qx) < 1e-7 and abs(qy) < 1e-7
        c, s = math.cos(angle), math.sin(angle)
        drawn = outline @ np.array([[c, s], [-s, c]]) + np.array(translation[k]).ravel()[:2]
        expected = hull_outline(1.255, 0.29) @ np.array([[math.cos(psi), math.sin(psi)], [-math.sin(psi), math.cos(psi)]]) + [x, y]
        np.testing.assert_allclose(drawn, expected, atol=1e-5)  # float32 in the file


def test_links_verdicts_and_region_are_recorded(recorded):
    scenario, result, path = recorded
    _, links = _columns(path, "/map/links")
    assert len(links[0]) == 9  # the paper's nine initial links
    _, region = _columns(path, "/map/target/region")
    np.testing.assert_allclose(np.mean(region[0][0][:-1], axis=0), [0.0, 0.0], atol=1e-6)  # centred on q0(0)


def test_the_recording_has_a_blueprint_and_verifies(recorded, tmp_path):
    _, _, path = recorded
    reader = RrdReader(path)
    assert [b.application_id for b in reader.blueprints()] == ["cybership-harness"]  # the default layout
    assert [r.application_id for r in reader.recordings()] == ["cybership-harness"]
    beside = Path(sys.executable).parent / "rerun"  # the CLI the rerun-sdk wheel installed
    rerun = str(beside) if beside.exists() else shutil.which("rerun")
    env = dict(os.environ, XDG_CONFIG_HOME=str(tmp_path / "c"), XDG_DATA_HOME=str(tmp_path / "d"),
               XDG_CACHE_HOME=str(tmp_path / "k"))
    out = subprocess.run([rerun, "rrd", "verify", str(path)], capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr


def test_contacts_are_recorded_in_a_collision(tmp_path):
    doc = {
        "duration": 10.0,
        "physics": {"timestep": 0.01},
        "fleet": {"initial_eta": [[0.0, 0.0, 0.0], [5.0, 0.0, 3.14159]]},
        "controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "tau": [2.0, 0.0, 0.0]}]}},
    }
    path = tmp_path / "r.rrd"
    result = runner.execute(parse(doc), recorder=Recorder(path))
    assert not result.verdicts["no_collision"].passed
    _, points = _columns(path, "/map/contacts")
    touching = [p for p in points if p]
    assert touching and abs(touching[-1][0][0] - 2.5) < 0.2  # where the bows meet, half-way


def test_a_run_stopped_by_a_fault_ends_every_margin_series_at_summarys(tmp_path):
    """NaN from the controller at t = 2.05 s, between two samples: bounded goes to -inf after the last sample; the
    recording's series still end where summary.json does."""
    import math as _math

    class NanLater:
        def reset(self, n, period):
            pass

        def act(self, obs):
            tau = np.zeros((obs.n, 3))
            tau[:, 0] = 1.0 if obs.t < 2.05 - 1e-9 else _math.nan
            return tau

    doc = {"duration": 4.0, "physics": {"timestep": 0.01, "record_period": 0.1},
           "fleet": {"initial_eta": [[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]]},
           "controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "tau": [0.0, 0.0, 0.0]}]}},
           "verdicts": {"settle_time": 0.0, "growth_window": 0.0}}
    path = tmp_path / "r.rrd"
    result = runner.execute(parse(doc), NanLater(), recorder=Recorder(path))
    assert result.fault.kind == "non_finite_tau" and result.fault.time == pytest.approx(2.05)
    for name, verdict in result.summary()["verdicts"].items():
        t, margins = _columns(path, f"/verdicts/{name}")
        expected = -math.inf if verdict["margin"] == "-inf" else verdict["margin"]
        assert np.array(margins)[-1, 0] == expected, name
        assert t[-1] == pytest.approx(2.05, abs=1e-9)


def test_a_thruster_run_records_its_actuators(tmp_path):
    """On thrusters the recording holds the actuators' actual values and forces, read back equal to the trajectory's
    (which the thruster tests check against the independent integration)."""
    from tests.test_thrusters import thruster_scenario

    path = tmp_path / "recording.rrd"
    result = runner.execute(thruster_scenario(duration=3.0), recorder=Recorder(path))
    tr = result.trajectory
    t, n2 = _columns(path, "/thrusters/n/1/n2")
    np.testing.assert_allclose(t, tr.t, atol=1e-9)
    np.testing.assert_array_equal(np.array(n2)[:, 0], tr.actuator[:, 0, 1])
    _, delta1 = _columns(path, "/thrusters/delta/1/delta1")
    np.testing.assert_array_equal(np.array(delta1)[:, 0], tr.actuator[:, 0, 3])
    _, lift = _columns(path, "/thrusters/force/1/L1")
    np.testing.assert_array_equal(np.array(lift)[:, 0], tr.thrust[:, 0, 3])
    assert np.abs(tr.thrust[-1, 0, 3]) > 0.01  # rudder 1 over, in the slipstream: it lifts


def test_a_failed_recording_helper_leaves_the_recording_to_the_runs_process(recorded, tmp_path, monkeypatch, capfd):
    """The helper process dies before it writes (here: its interpreter exits with status 3): the run's process writes
    the recording itself, with a one-line warning that says why, and the file holds what the helper's would have."""
    import harness.outputs.recording as recording

    scenario, result, helper_path = recorded
    start = recording._Helper.start

    def broken():
        helper = start()
        helper.process.kill()
        helper.process.wait()
        helper.process = subprocess.Popen([sys.executable, "-c", "import sys; sys.stderr.write('boom\\n'); "
                                           "sys.exit(3)"], stdin=subprocess.PIPE, stderr=subprocess.PIPE)
        return helper

    monkeypatch.setattr(recording._Helper, "start", staticmethod(broken))
    path = tmp_path / "recording.rrd"
    recorder = Recorder(path, helper=True)
    runner.execute(scenario, recorder=recorder)
    recorder.close()
    assert recorder.helper_failed is not None and path.exists()
    warning = [line for line in capfd.readouterr().err.splitlines() if "helper process failed" in line]
    assert len(warning) == 1 and "boom" in warning[0], warning
    for entity in ("/tau/3/X", "/verdicts/no_collision", "/controller/potentials/V1", "/map/vessels/2/hull"):
        t_ours, rows_ours = _columns(path, entity)
        t_helper, rows_helper = _columns(helper_path, entity)
        np.testing.assert_array_equal(t_ours, t_helper)
        assert rows_ours == rows_helper, entity


def test_a_recording_helper_that_is_never_given_a_run_is_stopped(tmp_path):
    recorder = Recorder(tmp_path / "recording.rrd", helper=True)
    process = recorder.helper.process
    recorder.close()
    assert process.poll() is not None and not (tmp_path / "recording.rrd").exists()


def test_runs_helper_imports_the_runs_own_harness_whatever_the_current_folder_holds(tmp_path):
    """`run` from a folder that holds another package named harness (a checkout, a worktree): the helper that writes
    the recording imports the run's own harness (the run's sys.path, not the current folder), and writes the
    file itself, with no warning; --overwrite leaves no earlier run's recording behind."""
    fake = tmp_path / "harness"
    fake.mkdir()
    (fake / "__init__.py").write_text("raise ImportError('the wrong harness')\n")
    cli = Path(sys.executable).parent / "cybership-harness"
    env = dict(os.environ, MUJOCO_GL="egl")
    out = tmp_path / "run"
    args = [str(cli), "run", "turning", "--duration", "2", "--out", str(out)]
    first = subprocess.run(args, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr[-2000:]
    assert "helper process failed" not in first.stderr and (out / "recording.rrd").exists()
    t_first, _ = _columns(out / "recording.rrd", "/tau/1/X")
    again = subprocess.run([*args[:4], "3", *args[5:], "--overwrite"], cwd=tmp_path, env=env, capture_output=True,
                           text=True, timeout=300)
    assert again.returncode == 0 and "helper process failed" not in again.stderr, again.stderr[-2000:]
    t_again, _ = _columns(out / "recording.rrd", "/tau/1/X")
    assert t_first[-1] == pytest.approx(2.0) and t_again[-1] == pytest.approx(3.0)  # this run's, not the first's
