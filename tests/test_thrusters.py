"""CyberShip II's thruster and rudder maps (harness/thrusters.py) against values worked out by hand from the maps
of issue 15 (Skjetne, Smogeli & Fossen 2004), and the allocation matrix against the issue's B."""

from __future__ import annotations

import numpy as np
import pytest

from harness import thrusters
from harness.params import CYBERSHIP2_THRUSTERS as P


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
    f = thrusters.forces([[20.0, 10.0, 30.0, 0.2, -0.1]], [0.3])
    assert f.shape == (1, 5)
    assert f[0, 3] == pytest.approx(thrusters.rudder_lift(0.2, thrusters.rudder_inflow(f[0, 0], 0.3)), abs=0)
    tau = thrusters.allocation_matrix() @ f[0]
    assert tau[0] == pytest.approx(f[0, 0] + f[0, 1]) and tau[2] == pytest.approx(
        0.078 * (f[0, 0] - f[0, 1]) + 0.466 * f[0, 2] - 0.549 * (f[0, 3] + f[0, 4]))


def test_the_limits_are_the_published_and_the_assumed_ones():
    assert P.n_max == 33.3 and P.delta_max == pytest.approx(np.deg2rad(35.0), abs=1e-15)
    assert thrusters.bow_thrust(P.n3_max) == pytest.approx(1.56822, abs=1e-12)  # the assumed limit's thrust
