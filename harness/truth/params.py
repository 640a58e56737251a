"""The truth model's parameter table: CyberShip II, 3 DOF (surge, sway, yaw).

This module is the *only* place where a physical constant of the vessel is written down. The MJCF files in
``models/`` are generated from it (:mod:`harness.truth.fleet`), the hydrodynamics callback reads it
(:mod:`harness.truth.hydrodynamics`), and the tests check the compiled ``MjModel`` against it.

Source: R. Skjetne, T. I. Fossen, P. V. Kokotovic, *Adaptive maneuvering, with experiments, for a model ship in a
marine control laboratory*, Automatica 41(2):289-298, 2005 (identification in R. Skjetne, O. N. Smogeli,
T. I. Fossen, *Modeling, identification, and adaptive maneuvering of CyberShip II*, MIC 25(1), 2004). This is the
parameter set Sun & Ge (2014) cite as [26]. The positive N_v, N_|v|v, N_|r|v and N_|v|r are real, not typos.
A second set circulates (Y_v = -0.8612, Y_|v|v = -36.2823, ...) and MSS ``initCS2.m`` is a different, linear model;
neither is used here.

Notation follows eq. (2) of the paper: ``M nu_dot = tau - C(nu) nu - D(nu) nu + R(psi)^T d``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

CITATION = (
    "Skjetne, Fossen & Kokotovic, Automatica 41(2):289-298, 2005 (identified in Skjetne, Smogeli & Fossen, "
    "MIC 25(1), 2004); cited by Sun & Ge (2014) as [26]"
)


def _p(value: float, unit: str, meaning: str) -> float:
    return field(default=value, metadata={"unit": unit, "meaning": meaning})


@dataclass(frozen=True)
class VesselParameters:
    """Rigid-body, added-mass and damping coefficients of one vessel, with units (eq. (2) of the paper).

    Hydrodynamic derivatives use SNAME notation: ``X_udot`` is dX/d(u_dot), ``Y_absv_v`` is Y_|v|v, and so on.
    ``I_z`` is the yaw inertia about the body origin CO (not about the centre of gravity).
    """

    name: str = field(default="cybership2", metadata={"unit": "", "meaning": "model name"})
    m: float = _p(23.800, "kg", "mass")
    I_z: float = _p(1.760, "kg m^2", "yaw moment of inertia about the body origin CO")
    x_g: float = _p(0.046, "m", "x coordinate of the centre of gravity in the body frame")
    X_udot: float = _p(-2.0, "kg", "surge added mass")
    Y_vdot: float = _p(-10.0, "kg", "sway added mass")
    Y_rdot: float = _p(0.0, "kg m", "sway added mass due to yaw acceleration")
    N_vdot: float = _p(0.0, "kg m", "yaw added mass due to sway acceleration")
    N_rdot: float = _p(-1.0, "kg m^2", "yaw added moment of inertia")
    X_u: float = _p(-0.72253, "kg/s", "linear surge damping")
    X_absu_u: float = _p(-1.32742, "kg/m", "quadratic surge damping X_|u|u")
    X_uuu: float = _p(-5.86643, "kg s/m^2", "cubic surge damping")
    Y_v: float = _p(-0.88965, "kg/s", "linear sway damping")
    Y_absv_v: float = _p(-36.47287, "kg/m", "quadratic sway damping Y_|v|v")
    Y_absr_v: float = _p(-0.805, "kg", "sway damping Y_|r|v")
    Y_r: float = _p(-7.250, "kg m/s", "linear sway damping due to yaw rate")
    Y_absv_r: float = _p(-0.845, "kg", "sway damping Y_|v|r")
    Y_absr_r: float = _p(-3.450, "kg m", "sway damping Y_|r|r")
    N_v: float = _p(0.03130, "kg m/s", "linear yaw damping due to sway")
    N_absv_v: float = _p(3.95645, "kg", "yaw damping N_|v|v")
    N_absr_v: float = _p(0.130, "kg m", "yaw damping N_|r|v")
    N_r: float = _p(-1.900, "kg m^2/s", "linear yaw damping")
    N_absv_r: float = _p(0.080, "kg m", "yaw damping N_|v|r")
    N_absr_r: float = _p(-0.750, "kg m^2", "yaw damping N_|r|r")
    length: float = _p(1.255, "m", "length between perpendiculars L_pp (hull geom length)")
    beam: float = _p(0.29, "m", "beam (hull geom width)")
    hull_height: float = _p(0.1, "m", "hull geom height: visual and contact only, not a ship measurement")

    def __post_init__(self) -> None:
        if self.m23 != self.m32:
            # The paper states M = M^T > 0 (Section II-A); MuJoCo's mass matrix is symmetric too.
            raise ValueError(f"{self.name}: M must be symmetric, but m23={self.m23} != m32={self.m32}")
        if self.izz_cg <= 0.0:
            raise ValueError(f"{self.name}: I_z - m x_g^2 = {self.izz_cg} must be positive")

    # --- entries of M, eq. (2) -------------------------------------------------------------------------------
    @property
    def m11(self) -> float:
        return self.m - self.X_udot

    @property
    def m22(self) -> float:
        return self.m - self.Y_vdot

    @property
    def m23(self) -> float:
        return self.m * self.x_g - self.Y_rdot

    @property
    def m32(self) -> float:
        return self.m * self.x_g - self.N_vdot

    @property
    def m33(self) -> float:
        return self.I_z - self.N_rdot

    @property
    def izz_cg(self) -> float:
        """Yaw inertia about the centre of gravity, I_z - m x_g^2 (kg m^2): what MuJoCo's <inertial> takes."""
        return self.I_z - self.m * self.x_g**2

    @property
    def mass_matrix(self) -> np.ndarray:
        """M of eq. (2), body frame, (3, 3)."""
        return np.array([[self.m11, 0.0, 0.0], [0.0, self.m22, self.m23], [0.0, self.m32, self.m33]])

    @property
    def rigid_body_mass_matrix(self) -> np.ndarray:
        """M_RB: the part of M that MuJoCo's rigid body already has (mass m at x_g, I_z about CO)."""
        mx = self.m * self.x_g
        return np.array([[self.m, 0.0, 0.0], [0.0, self.m, mx], [0.0, mx, self.I_z]])

    @property
    def added_mass_matrix(self) -> np.ndarray:
        """M_A = M - M_RB: what the hydrodynamics callback adds to MuJoCo's mass matrix."""
        return self.mass_matrix - self.rigid_body_mass_matrix

    def replace(self, **changes: float) -> "VesselParameters":
        """A copy with some coefficients changed (for sensitivity studies and decoupled test vessels)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def table(cls) -> list[tuple[str, float, str, str]]:
        """Rows (symbol, value, unit, meaning) of the default table, for documentation and tests."""
        default = cls()
        rows = []
        for f in dataclasses.fields(cls):
            if f.name == "name":
                continue
            rows.append((f.name, getattr(default, f.name), f.metadata["unit"], f.metadata["meaning"]))
        return rows


#: The coefficients each factor of a scenario's ``[truth]`` section scales (truth-model mismatch).
MISMATCH_GROUPS = {
    "mass": ("m", "I_z"),  # the rigid body: m and the yaw inertia about CO (so I_z - m x_g^2 scales too)
    "added_mass": ("X_udot", "Y_vdot", "Y_rdot", "N_vdot", "N_rdot"),  # every coefficient of M_A
    "linear_damping": ("X_u", "Y_v", "Y_r", "N_v", "N_r"),
    "nonlinear_damping": ("X_absu_u", "X_uuu", "Y_absv_v", "Y_absr_v", "Y_absv_r", "Y_absr_r", "N_absv_v",
                          "N_absr_v", "N_absv_r", "N_absr_r"),  # every other damping coefficient
}


def mismatched(params: VesselParameters, factors: dict) -> VesselParameters:
    """The truth model with the coefficients of each group of :data:`MISMATCH_GROUPS` multiplied by its factor
    (``factors``: group -> factor; a missing group, or a factor of 1, leaves it as it is). The controller's nominal
    model is not this: it stays the table's (the point of a mismatch)."""
    changes = {}
    for group, factor in factors.items():
        if factor != 1.0:
            changes.update({name: getattr(params, name) * float(factor) for name in MISMATCH_GROUPS[group]})
    return params.replace(**changes) if changes else params


@dataclass(frozen=True)
class ThrusterParameters:
    """CyberShip II's actuators: two main propellers with rudders behind them and a bow tunnel
    thruster, as identified by Skjetne, Smogeli & Fossen (MIC 25(1), 2004), with the numbers quoted from
    it. Sites are in body axes from the origin CO. The values marked *assumed* are not published: they are choices,
    documented in models/README.md. The maps are :mod:`harness.truth.thrusters`."""

    Tp_nn: float = _p(3.65034e-3, "N s^2", "main propeller, forward: T = Tp_nn |n| n - Tp_nu |n| u_r")
    Tp_nu: float = _p(1.52468e-4, "N s^2/m", "main propeller, forward: the advance-speed term")
    Tm_nn: float = _p(5.10256e-3, "N s^2", "main propeller, reverse: T = Tm_nn |n| n - Tm_nu |n| u_r")
    Tm_nu: float = _p(4.55822e-2, "N s^2/m", "main propeller, reverse: the advance-speed term")
    T3_nn: float = _p(1.56822e-4, "N s^2", "bow thruster: T3 = T3_nn |n3| n3")
    L_d_ahead: float = _p(6.43306, "N s^2/(m^2 rad)", "rudder lift, inflow ahead: (L_d delta - L_dd |delta| delta) "
                          "|u_rud| u_rud")
    L_dd_ahead: float = _p(5.83594, "N s^2/(m^2 rad^2)", "rudder lift, inflow ahead: the quadratic term")
    L_d_astern: float = _p(3.19573, "N s^2/(m^2 rad)", "rudder lift, inflow astern (u_rud < 0)")
    L_dd_astern: float = _p(2.34356, "N s^2/(m^2 rad^2)", "rudder lift, inflow astern: the quadratic term")
    k_u: float = _p(0.5, "-", "rudder inflow: the share of the propeller's slipstream the rudder sees")
    rho: float = _p(1000.0, "kg/m^3", "water density")
    propeller_diameter: float = _p(0.06, "m", "main propeller diameter d (the sources disagree: 0.06 or 0.08 m)")
    n_max: float = _p(33.3, "rev/s", "main propeller speed limit (the 2000 rpm of the towing tests)")
    n3_max: float = _p(100.0, "rev/s", "bow thruster speed limit, *assumed*: T3_nn n3_max^2 = 1.57 N, the order of "
                       "the published |Y| <= 1.5 N")
    delta_max: float = _p(0.6108652381980153, "rad", "rudder angle limit, 35 degrees")
    propeller_time_constant: float = _p(0.25, "s", "first-order lag of n, *assumed* (none identified)")
    rudder_time_constant: float = _p(0.25, "s", "first-order lag of delta, *assumed* (none identified)")
    x_propeller: float = _p(-0.499, "m", "main propellers' site x")
    y_propeller: float = _p(0.078, "m", "main propellers' site |y| (propeller 1 at -y, 2 at +y)")
    x_bow: float = _p(0.466, "m", "bow thruster's site x (y = 0)")
    x_rudder: float = _p(-0.549, "m", "rudders' site x (each behind its propeller, at the same |y|)")

    @property
    def sites(self) -> np.ndarray:
        """(5, 2) sites of [propeller 1, propeller 2, bow thruster, rudder 1, rudder 2], body axes from CO, m."""
        y = self.y_propeller
        return np.array([[self.x_propeller, -y], [self.x_propeller, y], [self.x_bow, 0.0], [self.x_rudder, -y],
                         [self.x_rudder, y]])

    @property
    def directions(self) -> np.ndarray:
        """(5, 2) unit directions of the forces: surge for the propellers, sway for the bow thruster and the
        rudders' lift."""
        return np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 1.0], [0.0, 1.0]])

    @classmethod
    def table(cls) -> list[tuple[str, float, str, str]]:
        default = cls()
        return [(f.name, getattr(default, f.name), f.metadata["unit"], f.metadata["meaning"])
                for f in dataclasses.fields(cls)]


CYBERSHIP2 = VesselParameters()
"""The CyberShip II parameter table used by the truth model (see the module docstring for its source)."""

CYBERSHIP2_THRUSTERS = ThrusterParameters()
"""CyberShip II's thrusters and rudders (see :class:`ThrusterParameters`)."""

MODELS = {"cybership2": CYBERSHIP2}
"""Vessel tables by the name a scenario's ``fleet.model`` uses."""


def parameter_markdown(params: VesselParameters = CYBERSHIP2) -> str:
    """The parameter table as it stands in ``models/README.md`` (a test checks that it is current)."""
    lines = ["| symbol | value | unit | meaning |", "|---|---|---|---|"]
    for name, value, unit, meaning in params.table():
        lines.append(f"| `{name}` | {value!r} | {unit} | {meaning.replace('|', chr(92) + '|')} |")
    derived = [
        ("m11 = m - X_udot", params.m11, "kg"),
        ("m22 = m - Y_vdot", params.m22, "kg"),
        ("m23 = m x_g - Y_rdot", params.m23, "kg m"),
        ("m32 = m x_g - N_vdot", params.m32, "kg m"),
        ("m33 = I_z - N_rdot", params.m33, "kg m^2"),
        ("I_zz about the CG = I_z - m x_g^2 (MJCF <inertial>)", params.izz_cg, "kg m^2"),
    ]
    lines += ["", "| derived (eq. (2)) | value | unit |", "|---|---|---|"]
    lines += [f"| {name} | {value:.10g} | {unit} |" for name, value, unit in derived]
    lines += ["", "Thrusters and rudders (`ThrusterParameters`; Skjetne, Smogeli & Fossen 2004, as three independent "
              "public copies give them; *assumed* marks a choice):", "", "| symbol | value | unit | meaning |", "|---|---|---|---|"]
    for name, value, unit, meaning in ThrusterParameters.table():
        lines.append(f"| `{name}` | {value!r} | {unit} | {meaning.replace('|', chr(92) + '|')} |")
    return "\n".join(lines)
