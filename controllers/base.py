"""The interface between the harness and a controller under test: what a factory is told, what a controller sees.

A controller is made by a factory, ``factory(context, **params) -> Controller``: :class:`ControllerContext` is what
the harness tells it of the scenario, and ``params`` are the scenario's keywords for it. A controller never sees
the simulator. Every control period the harness hands it the fleet's observations and
takes back body-frame forces tau_i = [X (N), Y (N), N (N m)] per vessel (eq. (2) of Sun & Ge, 2014). This package
imports neither ``mujoco`` nor the harness.

:class:`Observations` packs one observation per vessel into arrays, so that a controller can be vectorised: row i
of ``eta`` and ``nu`` is what vessel i measures of itself, and each row of the edge arrays is something one vessel
(``edge_i``) knows about one neighbour (``edge_j``): the neighbour's eta and nu, whether it is in G_i (fixed at
t = 0 by eq. (5)) and whether it is in H_i(t) (inside the danger radius r), and the age of that information (0 over
a perfect link; with a delay, lost messages or noise, ``[links]`` and ``[sensors]`` of the scenario, the values are
what arrived, as old as ``edge_age`` says). Nothing else is in it.
:meth:`Observations.vessel` gives vessel i's own observation as a :class:`Observation`.

**Two interfaces.** A fleet controller (:class:`Controller`, the default) gets the packed :class:`Observations` and
returns every vessel's tau; it is decentralised only if it keeps to each row's own data, which the harness can check
(``--check-information-structure``) but not enforce. A factory that declares ``per_vessel=True`` makes one
controller per vessel (:class:`VesselController`): instance i gets only vessel i's :class:`Observation` and returns
tau_i, so it is decentralised by construction. The bundled laws are made this way.

**A factory owns its parameters.** The scenario's ``[controller.params]`` are validated against what the factory
declares, before the run: by its signature (the keywords after the context, typed by their annotations ``float``,
``int``, ``str`` or ``bool``, or unannotated by a float, int, str or bool default), or, with units and meanings, by
:func:`declare`::

    @declare(Parameter("kp", float, 0.4, unit="1/s^2", doc="position gain", nonnegative=True),
             needs_target=True)
    def make(context, *, kp):
        ...

Either way the factory is called as ``factory(context, **params)``, every declared parameter given (its default when
the scenario does not set it).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Protocol

import numpy as np


def to_earth(c, s, v: np.ndarray) -> np.ndarray:
    """R(psi) v of eq. (1) for body-frame v (..., 2 or 3), with c, s = cos, sin of psi: x, y rotated, yaw as it is."""
    x, y = v[..., 0], v[..., 1]
    out = np.empty(np.broadcast(c, x).shape + (v.shape[-1],))
    out[..., 0] = c * x - s * y
    out[..., 1] = s * x + c * y
    if v.shape[-1] == 3:
        out[..., 2] = v[..., 2]
    return out


def to_body(c, s, v: np.ndarray) -> np.ndarray:
    """R(psi)^T v for earth-frame v (..., 2 or 3): the inverse of :func:`to_earth`."""
    x, y = v[..., 0], v[..., 1]
    out = np.empty(np.broadcast(c, x).shape + (v.shape[-1],))
    out[..., 0] = c * x + s * y
    out[..., 1] = -s * x + c * y
    if v.shape[-1] == 3:
        out[..., 2] = v[..., 2]
    return out


@dataclass(frozen=True)
class TargetState:
    """The moving target region as every vessel is told it (Section II-A): centre q0(t) and its derivatives.

    psi_d is the desired heading, atan2(q0y_dot, q0x_dot) continued in time (not the paper's atan; see
    ``controllers.potentials``), or the path's fixed heading when the target does not move.
    """

    t: float
    q0: np.ndarray  # (2,) m
    dq0: np.ndarray  # (2,) m/s
    ddq0: np.ndarray  # (2,) m/s^2
    dddq0: np.ndarray  # (2,) m/s^3
    psi_d: float  # rad
    dpsi_d: float  # rad/s
    ddpsi_d: float  # rad/s^2
    radius: float  # r0, m

    @property
    def eta_d(self) -> np.ndarray:
        """eta_{i,d} = [q0x, q0y, psi_d] (after eq. (7))."""
        return np.array([self.q0[0], self.q0[1], self.psi_d])

    @property
    def deta_d(self) -> np.ndarray:
        return np.array([self.dq0[0], self.dq0[1], self.dpsi_d])

    @property
    def ddeta_d(self) -> np.ndarray:
        return np.array([self.ddq0[0], self.ddq0[1], self.ddpsi_d])


@dataclass(frozen=True)
class Neighbour:
    vessel: int
    eta: np.ndarray
    nu: np.ndarray
    in_g: bool  # j in G_i: a communication link since t = 0 (eq. (5))
    in_h: bool  # j in H_i(t): inside the danger radius now
    age: float = 0.0  # s: how old eta and nu are (the link's delay, and the time since the last message arrived)


@dataclass(frozen=True)
class Observation:
    """What vessel ``vessel`` knows at time ``t``, and nothing else: its own eta and nu, the target, and what it
    received of its neighbours (the vessels j in G_i, eq. (5), or in H_i(t), Definition 2), one row per neighbour.

    This is what a per-vessel controller's ``act`` receives (:class:`VesselController`), and what
    :meth:`Observations.vessel` unpacks: the edge arrays are the rows of :class:`Observations` whose ``edge_i`` is
    ``vessel``, in their order there, as copies. Another vessel's own row is not in it.
    """

    vessel: int
    t: float
    eta: np.ndarray  # [x (m), y (m), psi (rad)], earth frame
    nu: np.ndarray  # [u (m/s), v (m/s), r (rad/s)], body frame
    target: TargetState | None
    edge_j: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # (k,) the neighbours (0-based)
    edge_eta: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (k, 3) eta_j as it arrived
    edge_nu: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (k, 3) nu_j as it arrived
    edge_in_g: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))  # (k,) j in G_i
    edge_in_h: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))  # (k,) j in H_i(t)
    edge_age: np.ndarray | None = None  # (k,) s: how old each row is (None: 0, perfect links)

    @property
    def neighbours(self) -> tuple[Neighbour, ...]:
        """The edge rows one by one, as :class:`Neighbour` records."""
        return tuple(
            Neighbour(int(self.edge_j[e]), self.edge_eta[e].copy(), self.edge_nu[e].copy(), bool(self.edge_in_g[e]),
                      bool(self.edge_in_h[e]), 0.0 if self.edge_age is None else float(self.edge_age[e]))
            for e in range(len(self.edge_j))
        )

    def as_fleet(self) -> "Observations":
        """This observation packed as :class:`Observations` of a fleet of one (row 0 is this vessel, every
        ``edge_i`` 0): a vectorised fleet law runs for one vessel as ``law.act(obs.as_fleet())[0]``."""
        return Observations(self.t, self.eta[None, :], self.nu[None, :], self.target,
                            edge_i=np.zeros(len(self.edge_j), dtype=int), edge_j=self.edge_j, edge_eta=self.edge_eta,
                            edge_nu=self.edge_nu, edge_in_g=self.edge_in_g, edge_in_h=self.edge_in_h,
                            edge_age=self.edge_age)


@dataclass(frozen=True)
class Observations:
    """One observation per vessel, packed (see the module docstring). E directed edges."""

    t: float
    eta: np.ndarray  # (N, 3)
    nu: np.ndarray  # (N, 3)
    target: TargetState | None = None
    edge_i: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # (E,) the vessel that knows
    edge_j: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # (E,) the neighbour it knows about
    edge_eta: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (E, 3) eta_j
    edge_nu: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (E, 3) nu_j
    edge_in_g: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))  # (E,) j in G_i
    edge_in_h: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))  # (E,) j in H_i(t)
    edge_age: np.ndarray | None = None  # (E,) s: the age of edge_eta, edge_nu (None: 0, perfect links)

    @property
    def n(self) -> int:
        return len(self.eta)

    def vessel(self, i: int) -> Observation:
        """Vessel i's own view: its rows, and the edge rows it knows (``edge_i == i``, in their order), as copies."""
        return self.vessels()[i]

    def vessels(self, target: TargetState | None | Any = ...) -> list[Observation]:
        """Every vessel's own view at once, in vessel order (one sort of the edge rows for all). Each array is a
        copy of that vessel's rows alone, never a view into the fleet's (whose base would hold every row).
        ``target`` replaces ``self.target`` in each (the harness gives a read-only copy)."""
        n = self.n
        target = self.target if target is ... else target
        order = np.argsort(self.edge_i, kind="stable")  # each vessel's edge rows, in their order
        bounds = np.searchsorted(self.edge_i[order], np.arange(n + 1)).tolist()
        j, e_eta, e_nu = self.edge_j[order], self.edge_eta[order], self.edge_nu[order]
        in_g, in_h = self.edge_in_g[order], self.edge_in_h[order]
        age = None if self.edge_age is None else self.edge_age[order]
        out = []
        for i in range(n):
            a, b = bounds[i], bounds[i + 1]
            out.append(Observation(i, self.t, self.eta[i].copy(), self.nu[i].copy(), target, j[a:b].copy(),
                                   e_eta[a:b].copy(), e_nu[a:b].copy(), in_g[a:b].copy(), in_h[a:b].copy(),
                                   None if age is None else age[a:b].copy()))
        return out


@dataclass(frozen=True)
class NominalModel:
    """What the controller may know of the vessel: M and C of eq. (2) and the known part kappa(nu) of the damping.

    ``linear_damping`` is D_L (3, 3) with kappa(nu) = -D_L nu, e.g. D_L = -[[X_u, 0, 0], [0, Y_v, Y_r], [0, N_v, N_r]].
    The nonlinear damping coefficients and the disturbance are unknown to the controller (eq. (4): g_i).
    """

    mass_matrix: np.ndarray  # (3, 3) M
    linear_damping: np.ndarray  # (3, 3) D_L

    def coriolis_times_nu(self, nu: np.ndarray) -> np.ndarray:
        """C(nu) nu of eq. (2) for nu (N, 3): c13 = -m22 v - m23 r, c23 = m11 u."""
        M = self.mass_matrix
        u, v, r = nu[:, 0], nu[:, 1], nu[:, 2]
        c13 = -M[1, 1] * v - M[1, 2] * r
        c23 = M[0, 0] * u
        return np.stack([c13 * r, c23 * r, -c13 * u - c23 * v], axis=1)

    def kappa(self, nu: np.ndarray) -> np.ndarray:
        """kappa(nu) = -D_L nu for nu (N, 3): the known part of -D(nu) nu (eq. (4))."""
        return -nu @ self.linear_damping.T


class Controller(Protocol):
    """What the harness calls. ``reset`` once before the first control step; ``act`` every control period, returning
    an (N, 3) array, row i the body-frame tau_i = [X (N), Y (N), N (N m)] of vessel i.

    A controller may declare ``commands = "actuators"`` (an attribute; the default is ``"tau"``): it then returns
    (N, 5) thruster commands [n1, n2, n3 (rev/s), delta1, delta2 (rad)] instead of tau, which bypass the harness's
    allocation. The registry refuses it unless the scenario has ``fleet.actuators = "thrusters"``."""

    def reset(self, n_vessels: int, control_period: float) -> None: ...

    def act(self, observations: Observations) -> np.ndarray: ...


class VesselController(Protocol):
    """One vessel's controller: what a factory declared ``per_vessel`` (:func:`declare`) returns. The harness calls
    the factory once per vessel, with ``context.vessel`` set to i, and hands each instance only vessel i's own
    :class:`Observation` (its own state, what arrived from its neighbours, the target), so a law made this way is
    decentralised by construction: another vessel's row is not there to read. ``act`` returns tau_i, shape (3,)
    (or (5,) thruster commands, with ``commands = "actuators"``).

    ``diagnostics`` (optional) is a :class:`Diagnostics` of this vessel alone: rows of shape (1, ...) for the
    per-vessel fields, and the pairs and links with ``vessel`` in them, by their fleet indices; V1 the part of the
    Lyapunov function this vessel's terms make. The harness joins the N into the fleet's."""

    def reset(self, n_vessels: int, control_period: float) -> None: ...

    def act(self, observation: Observation) -> np.ndarray: ...


@dataclass
class NativeStep:
    """A per-vessel controller's compiled step, for the harness's native loop (what its ``native()`` returns; see
    ``docs/your-controller.md``, "A compiled step: the native loop").

    ``kernel`` is a numba ``@njit`` function (``cache=True, nogil=True``), called every control period for each
    vessel i as ``kernel(i, t, eta, nu, target, edge_i, edge_j, edge_eta, edge_nu, edge_in_g, edge_in_h, args,
    tau)``: eta and nu (1, 3) are vessel i's own rows, target (9,) is [q0x, q0y, dq0x, dq0y, dpsi_d, ddq0x, ddq0y,
    ddpsi_d, psi_d], the edge arrays are vessel i's own edge rows as :class:`Observation` has them (``edge_i`` all
    0: the row of a fleet of one), and it writes tau (1, 3). ``args`` is a tuple of arrays, this vessel's state and
    constants, each with a leading axis of length 1; the harness stacks the N vessels' along that axis and hands the
    kernel the stack, of which it must read and write row i only. ``load(rows)`` is called with this vessel's rows
    of the stack (views, in the order of ``args``) when the harness hands control back: at recorded steps and at
    the end, so that the controller's state and ``diagnostics`` are what its Python ``act`` would have left.

    A fleet controller (not made per vessel) may declare one too: its kernel is called once per control period with
    i = -1 and the whole fleet's arrays (eta, nu and tau (N, 3), every edge row), its ``args`` are used as they are
    (no stacking), and ``load(args)`` gets them back.
    """

    kernel: Callable
    args: tuple
    load: Callable
    #: optional: ``diagnostics(args)``, the fleet's :class:`Diagnostics` read from the whole stack (every vessel's
    #: rows), exactly as the harness joins the vessels' own (:class:`harness.loop.controller.PerVessel`); with it,
    #: the native loop records the diagnostics without handing each vessel its rows at every recorded step
    diagnostics: Callable | None = None


@dataclass
class Diagnostics:
    """What a controller may offer for inspection, as its attribute ``diagnostics``, read after every ``act``.

    Every field is optional (None: not offered). The harness records what it finds, under ``controller/`` in the
    recording, labelled as the controller's own; it judges nothing by it (the verdicts rest on what the harness
    measures). Shapes: N vessels, M unordered pairs, K unordered links.
    """

    alpha: np.ndarray | None = None  # (N, 3) the virtual control alpha_i (Step 1, eq. (21)), body frame
    w_norm: np.ndarray | None = None  # (N,) ||W_hat_i||, the size of an adaptive weight matrix
    P_i0: np.ndarray | None = None  # (N,) target potentials (eq. (8))
    pairs: np.ndarray | None = None  # (M, 2) pairs i < j (0-based) whose collision potential is listed
    P_ij: np.ndarray | None = None  # (M,) collision potentials (eq. (9))
    links: np.ndarray | None = None  # (K, 2) links i < j (0-based) whose connectivity potential is listed
    Q_ij: np.ndarray | None = None  # (K,) connectivity potentials (eq. (10))
    V1: float | None = None  # the Lyapunov function of Step 1: sum P_i0 + ordered sums of P_ij and Q_ij


@dataclass(frozen=True)
class ControllerContext:
    """What the harness tells a controller factory about the scenario it will run in.

    Fleet-wide facts only, the same for every vessel: a decentralised controller needs nothing else to be built. A
    per-vessel factory (:func:`declare`, ``per_vessel=True``) is told which vessel it makes a controller for.
    """

    n_vessels: int  # N
    control_period: float  # s: tau is held this long (zero-order hold)
    nominal: NominalModel  # what the controller may know of each vessel: M, C and kappa(nu) = -D_L nu (eq. (4))
    collision_distance: float  # L, m: pairs closer than this have collided (eq. (9))
    danger_radius: float  # r, m: H_i(t) holds the vessels within r of vessel i (Definition 2)
    communication_radius: float | None  # R, m: G_i holds the vessels within R at t = 0 (eq. (5)); None: no links
    target_radius: float | None  # r0, m, of the target region; None when the scenario has no [target]
    thrust_limits: tuple[float, float, float] | None  # [X_max (N), Y_max (N), N_max (N m)], or None (unlimited)
    vessel: int | None = None  # the vessel a per-vessel controller is made for (0-based); None for a fleet one


#: Every field a controller is given, with its shape, unit and meaning, declared next to the classes that hold them:
#: ``{class name: (how a controller reaches it, ((name, shape, unit, meaning), ...))}``, a row for every field,
#: property and public method. The documentation's tables are made from it (``docs/hooks.py``), and a test checks that
#: each class's rows name exactly its fields, properties and methods. Shapes: N vessels, E directed edges, "-" a
#: scalar; a unit per component where they differ.
INTERFACE_FIELDS: dict[str, tuple[str, tuple[tuple[str, str, str, str], ...]]] = {
    "Observations": ("obs.", (
        ("t", "-", "s", "the time of this control step"),
        ("eta", "(N, 3)", "m, m, rad", "row i: vessel i's own [x, y, psi] as it measures it, earth frame"),
        ("nu", "(N, 3)", "m/s, m/s, rad/s", "row i: vessel i's own [u, v, r] as it measures it, body frame"),
        ("target", "TargetState or None", "-", "the target region, as every vessel is told it (`obs.target.`, "
                                               "below); None when the scenario has no `[target]`"),
        ("edge_i", "(E,) int", "-", "edge row e is something vessel `edge_i[e]` knows (0-based) ..."),
        ("edge_j", "(E,) int", "-", "... about its neighbour, vessel `edge_j[e]` (0-based)"),
        ("edge_eta", "(E, 3)", "m, m, rad", "the neighbour's eta, as vessel `edge_i` received it"),
        ("edge_nu", "(E, 3)", "m/s, m/s, rad/s", "the neighbour's nu, as vessel `edge_i` received it"),
        ("edge_in_g", "(E,) bool", "-", "j is in G_i: linked since t = 0 (within R then, eq. (5))"),
        ("edge_in_h", "(E,) bool", "-", "j is in H_i(t): within the danger radius r now (Definition 2)"),
        ("edge_age", "(E,) or None", "s", "how old each edge row is, over the imperfect links of `[links]`; None "
                                          "over perfect ones (age 0)"),
        ("n", "int", "-", "N, the number of vessels (a property)"),
        ("vessel(i)", "Observation", "-", "vessel i's own view, unpacked (`obs.vessel(i).`, below)"),
        ("vessels()", "list of Observation", "-", "every vessel's own view at once, in vessel order"),
    )),
    "TargetState": ("obs.target.", (
        ("t", "-", "s", "the time the target is given for"),
        ("q0", "(2,)", "m", "the region's centre, earth frame"),
        ("dq0", "(2,)", "m/s", "its velocity"),
        ("ddq0", "(2,)", "m/s^2", "its acceleration"),
        ("dddq0", "(2,)", "m/s^3", "its third derivative"),
        ("psi_d", "-", "rad", "the desired heading: atan2(dq0[1], dq0[0]) continued in time, or the path's fixed "
                              "heading when the target does not move"),
        ("dpsi_d", "-", "rad/s", "its first derivative"),
        ("ddpsi_d", "-", "rad/s^2", "its second derivative"),
        ("radius", "-", "m", "r0, the region's radius"),
        ("eta_d", "(3,)", "m, m, rad", "[q0x, q0y, psi_d], eta_{i,d} after eq. (7) (a property)"),
        ("deta_d", "(3,)", "m/s, m/s, rad/s", "[dq0x, dq0y, dpsi_d] (a property)"),
        ("ddeta_d", "(3,)", "m/s^2, m/s^2, rad/s^2", "[ddq0x, ddq0y, ddpsi_d] (a property)"),
    )),
    "Observation": ("obs.vessel(i).", (
        ("vessel", "int", "-", "i (0-based)"),
        ("t", "-", "s", "the time of this control step"),
        ("eta", "(3,)", "m, m, rad", "its own [x, y, psi], earth frame"),
        ("nu", "(3,)", "m/s, m/s, rad/s", "its own [u, v, r], body frame"),
        ("target", "TargetState or None", "-", "as `obs.target`"),
        ("edge_j", "(k,) int", "-", "the k neighbours it knows about (0-based): the edge rows with `edge_i == i`"),
        ("edge_eta", "(k, 3)", "m, m, rad", "each neighbour's eta, as vessel i received it"),
        ("edge_nu", "(k, 3)", "m/s, m/s, rad/s", "each neighbour's nu, as vessel i received it"),
        ("edge_in_g", "(k,) bool", "-", "j is in G_i (eq. (5))"),
        ("edge_in_h", "(k,) bool", "-", "j is in H_i(t) (Definition 2)"),
        ("edge_age", "(k,) or None", "s", "how old each row is; None over perfect links"),
        ("neighbours", "tuple of Neighbour", "-", "the same rows one by one (a property; "
                                                  "`obs.vessel(i).neighbours[k].`, below)"),
        ("as_fleet()", "Observations", "-", "packed as a fleet of one (row 0, every `edge_i` 0): a vectorised law "
                                            "runs for one vessel as `law.act(obs.as_fleet())[0]`"),
    )),
    "Neighbour": ("obs.vessel(i).neighbours[k].", (
        ("vessel", "int", "-", "j, the neighbour (0-based)"),
        ("eta", "(3,)", "m, m, rad", "its eta, as vessel i received it"),
        ("nu", "(3,)", "m/s, m/s, rad/s", "its nu, as vessel i received it"),
        ("in_g", "bool", "-", "j is in G_i (eq. (5))"),
        ("in_h", "bool", "-", "j is in H_i(t) (Definition 2)"),
        ("age", "-", "s", "how old eta and nu are (0 over a perfect link)"),
    )),
    "ControllerContext": ("context.", (
        ("n_vessels", "int", "-", "N, the number of vessels"),
        ("control_period", "-", "s", "how long each tau is held (zero-order hold)"),
        ("nominal", "NominalModel", "-", "what the controller may know of each vessel (`context.nominal.`, below); "
                                         "never the nonlinear damping or the disturbance"),
        ("collision_distance", "-", "m", "L: pairs closer than this have collided (eq. (9))"),
        ("danger_radius", "-", "m", "r: H_i(t) holds the vessels within r of vessel i (Definition 2)"),
        ("communication_radius", "- or None", "m", "R: G_i holds the vessels within R at t = 0 (eq. (5)); None "
                                                   "without links"),
        ("target_radius", "- or None", "m", "r0 of the target region; None when the scenario has no `[target]`"),
        ("thrust_limits", "(3,) or None", "N, N, N m", "[X_max, Y_max, N_max]; None when tau is unlimited"),
        ("vessel", "int or None", "-", "i (0-based), for a per-vessel factory (`declare(per_vessel=True)`); None for "
                                       "a fleet controller"),
    )),
    "NominalModel": ("context.nominal.", (
        ("mass_matrix", "(3, 3)", "kg, kg m, kg m^2", "M of eq. (2), rigid body and added mass"),
        ("linear_damping", "(3, 3)", "kg/s, kg m/s, kg m^2/s", "D_L, the linear damping: kappa(nu) = -D_L nu"),
        ("coriolis_times_nu(nu)", "(N, 3) -> (N, 3)", "N, N, N m", "C(nu) nu of eq. (2)"),
        ("kappa(nu)", "(N, 3) -> (N, 3)", "N, N, N m", "-D_L nu: the known part of -D(nu) nu (eq. (4))"),
    )),
}


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


#: The default of a parameter that the scenario must set.
REQUIRED: Any = _Required()

#: The value types a :class:`Parameter` can take, by name. ``float``, ``int``, ``str`` and ``bool`` may be given as
#: the Python types. ``vec2`` and ``vec3`` are lists of 2 or 3 numbers (given to the factory as tuples of floats);
#: ``segments`` is open-loop input (``[{ start, tau = [X, Y, N] }, ...]`` or ``command = [n1, n2, n3, delta1,
#: delta2]``, given as a list of ``(start, values)``); ``table`` is any TOML table; ``any`` is any TOML value, unchecked.
PARAMETER_TYPES = ("float", "int", "str", "bool", "vec2", "vec3", "segments", "table", "any")


@dataclass(frozen=True)
class Parameter:
    """One keyword of a controller factory, as ``[controller.params]`` sets it: its type, default, unit and meaning.

    ``type`` is one of :data:`PARAMETER_TYPES` (or ``float``, ``int``, ``str``, ``bool``). ``default`` is
    :data:`REQUIRED` for a parameter the scenario must set, or None for one the factory fills in itself (say so in
    ``default_doc``). ``choices``, ``positive`` and ``nonnegative`` are checked before the run.
    """

    name: str
    type: Any = "float"
    default: Any = REQUIRED
    unit: str = ""
    doc: str = ""
    choices: tuple = ()
    positive: bool = False
    nonnegative: bool = False
    default_doc: str | None = None  # how the default reads in the docs, when the factory derives it

    @property
    def type_name(self) -> str:
        """The type as :data:`PARAMETER_TYPES` names it."""
        return self.type.__name__ if isinstance(self.type, type) else str(self.type)


@dataclass(frozen=True)
class Declaration:
    """What a factory declares: its parameters, whether it needs the scenario's ``[target]``, whether it closes
    the loop (the paper's conditions on the initial fleet apply only to one that does), and whether it makes one
    controller per vessel (:class:`VesselController`) instead of one for the fleet (:class:`Controller`)."""

    parameters: tuple[Parameter, ...] = ()
    needs_target: bool = False
    closes_loop: bool = True
    per_vessel: bool = False


def declare(*parameters: Parameter, needs_target: bool = False, closes_loop: bool = True,
            per_vessel: bool = False) -> Callable:
    """Declare a factory's parameters (a decorator): it sets ``factory.declaration``, a :class:`Declaration`.
    ``per_vessel=True``: the harness calls the factory once per vessel (``context.vessel`` = i) and each controller
    sees only its own vessel's :class:`Observation`."""

    def mark(factory):
        factory.declaration = Declaration(tuple(parameters), needs_target, closes_loop, per_vessel)
        return factory

    return mark
