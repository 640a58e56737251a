"""The moving target region q0(t) of Section II-A, with the derivatives the controller is told.

Paths (``[target] path``):

* ``sinusoid``: q0(t) = start + [speed t, amplitude sin(omega t)] (the paper's, Section IV: speed 1, amplitude 20,
  omega 0.1);
* ``line``: q0(t) = start + speed t [cos(heading), sin(heading)];
* ``circle``: q0(t) = center + path_radius [cos(omega t), sin(omega t)];
* ``stationary``: q0 = start, with a fixed desired heading.

The desired heading: the paper defines psi_d = arctan(q0y_dot / q0x_dot), which flips by pi when q0x_dot < 0 and is
undefined when the target stops. Here psi_d = atan2(q0y_dot, q0x_dot), continued in time (no jumps of 2 pi: each
path's formula below is continuous), and the fixed ``heading`` when the target does not move. Its derivatives are
psi_d_dot = (x' y'' - y' x'') / |q0'|^2 and psi_d_ddot from q0's third derivative.
"""

from __future__ import annotations

import math

import numpy as np

from controllers.base import TargetState

PATHS = ("sinusoid", "line", "circle", "stationary")


class Target:
    """q0(t) and its derivatives for a validated ``[target]`` table."""

    def __init__(self, path: str, radius: float, params: dict):
        self.path = path
        self.radius = float(radius)
        self.p = params

    def derivatives(self, t):
        """q0 and its first three derivatives at the times t (T,), each (T, 2)."""
        p = self.p
        t = np.asarray(t, float)
        zero, one = np.zeros_like(t), np.ones_like(t)
        if self.path == "sinusoid":
            (x0, y0), v, a, w = p["start"], p["speed"], p["amplitude"], p["omega"]
            sn, cs = np.sin(w * t), np.cos(w * t)
            return (np.stack([x0 + v * t, y0 + a * sn], axis=1), np.stack([v * one, a * w * cs], axis=1),
                    np.stack([zero, -a * w * w * sn], axis=1), np.stack([zero, -a * w**3 * cs], axis=1))
        if self.path == "line":
            (x0, y0), v, h = p["start"], p["speed"], p["heading"]
            e = np.array([math.cos(h), math.sin(h)])
            z = np.zeros((len(t), 2))
            return np.array([x0, y0]) + (v * t)[:, None] * e, v * e + z, z, z.copy()
        if self.path == "circle":
            (cx, cy), rho, w = p["center"], p["path_radius"], p["omega"]
            sn, cs = np.sin(w * t), np.cos(w * t)
            return (np.stack([cx + rho * cs, cy + rho * sn], axis=1), rho * w * np.stack([-sn, cs], axis=1),
                    -rho * w * w * np.stack([cs, sn], axis=1), rho * w**3 * np.stack([sn, -cs], axis=1))
        if self.path == "stationary":
            z = np.zeros((len(t), 2))
            return np.array(p["start"], float) + z, z, z.copy(), z.copy()
        raise ValueError(f"unknown path {self.path!r}")

    def heading(self, t, dq, ddq, dddq):
        """psi_d, psi_d_dot, psi_d_ddot at the times t (T,), each (T,) (see the module docstring)."""
        p = self.p
        t = np.asarray(t, float)
        if self.path in ("stationary", "line"):
            return np.full(len(t), float(p["heading"])), np.zeros(len(t)), np.zeros(len(t))
        if self.path == "circle":
            w = p["omega"]
            psi = w * t + math.copysign(math.pi / 2, w)  # tangent of the circle, continuous in t
        else:  # sinusoid: speed != 0 keeps x' of one sign, so atan(y'/x') (+ pi when x' < 0) is continuous
            psi = np.arctan(dq[:, 1] / dq[:, 0]) + np.where(dq[:, 0] < 0, math.pi, 0.0)
        x1, y1 = dq[:, 0], dq[:, 1]
        x2, y2 = ddq[:, 0], ddq[:, 1]
        x3, y3 = dddq[:, 0], dddq[:, 1]
        speed2 = x1 * x1 + y1 * y1
        num = x1 * y2 - y1 * x2
        dpsi = num / speed2
        ddpsi = ((x1 * y3 - y1 * x3) * speed2 - num * 2.0 * (x1 * x2 + y1 * y2)) / speed2**2
        return psi, dpsi, ddpsi

    def table(self, times) -> "TargetTable":
        """The target at every one of ``times`` (T,), computed at once (the environment's control times)."""
        t = np.asarray(times, float)
        q, dq, ddq, dddq = self.derivatives(t)
        psi, dpsi, ddpsi = self.heading(t, dq, ddq, dddq)
        return TargetTable(t, q, dq, ddq, dddq, psi, dpsi, ddpsi, self.radius)

    def state(self, t: float) -> TargetState:
        """The target at one time t."""
        return self.table([float(t)]).state(0)


class TargetTable:
    """The target at a list of times, row by row (:meth:`Target.table`)."""

    def __init__(self, t, q, dq, ddq, dddq, psi, dpsi, ddpsi, radius):
        self.t, self.q, self.dq, self.ddq, self.dddq = t, q, dq, ddq, dddq
        self.psi, self.dpsi, self.ddpsi, self.radius = psi, dpsi, ddpsi, radius

    def state(self, k: int) -> TargetState:
        return TargetState(float(self.t[k]), self.q[k].copy(), self.dq[k].copy(), self.ddq[k].copy(),
                           self.dddq[k].copy(), float(self.psi[k]), float(self.dpsi[k]), float(self.ddpsi[k]),
                           self.radius)


def target_of(scenario) -> Target | None:
    """The :class:`Target` of a scenario's ``[target]`` section, or None when it has none."""
    if scenario.target is None:
        return None
    return Target(scenario.target.kind, scenario.target.params["radius"], scenario.target.params)
