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

    def derivatives(self, t: float):
        """q0, q0', q0'', q0''' at t, each (2,)."""
        p = self.p
        if self.path == "sinusoid":
            (x0, y0), v, a, w = p["start"], p["speed"], p["amplitude"], p["omega"]
            sn, cs = math.sin(w * t), math.cos(w * t)
            return (np.array([x0 + v * t, y0 + a * sn]), np.array([v, a * w * cs]),
                    np.array([0.0, -a * w * w * sn]), np.array([0.0, -a * w**3 * cs]))
        if self.path == "line":
            (x0, y0), v, h = p["start"], p["speed"], p["heading"]
            e = np.array([math.cos(h), math.sin(h)])
            return np.array([x0, y0]) + v * t * e, v * e, np.zeros(2), np.zeros(2)
        if self.path == "circle":
            (cx, cy), rho, w = p["center"], p["path_radius"], p["omega"]
            sn, cs = math.sin(w * t), math.cos(w * t)
            return (np.array([cx + rho * cs, cy + rho * sn]), rho * w * np.array([-sn, cs]),
                    -rho * w * w * np.array([cs, sn]), rho * w**3 * np.array([sn, -cs]))
        if self.path == "stationary":
            return np.array(p["start"], float), np.zeros(2), np.zeros(2), np.zeros(2)
        raise ValueError(f"unknown path {self.path!r}")

    def heading(self, t: float, dq, ddq, dddq):
        """psi_d, psi_d_dot, psi_d_ddot (see the module docstring)."""
        p = self.p
        if self.path in ("stationary", "line"):
            return float(p["heading"]), 0.0, 0.0
        if self.path == "circle":
            w = p["omega"]
            psi = w * t + math.copysign(math.pi / 2, w)  # tangent of the circle, continuous in t
        else:  # sinusoid: speed != 0 keeps x' of one sign, so atan(y'/x') (+ pi when x' < 0) is continuous
            psi = math.atan(dq[1] / dq[0]) + (math.pi if dq[0] < 0 else 0.0)
        x1, y1 = dq
        x2, y2 = ddq
        x3, y3 = dddq
        speed2 = x1 * x1 + y1 * y1
        num = x1 * y2 - y1 * x2
        dpsi = num / speed2
        ddpsi = ((x1 * y3 - y1 * x3) * speed2 - num * 2.0 * (x1 * x2 + y1 * y2)) / speed2**2
        return psi, dpsi, ddpsi

    def state(self, t: float) -> TargetState:
        q, dq, ddq, dddq = self.derivatives(t)
        psi, dpsi, ddpsi = self.heading(t, dq, ddq, dddq)
        return TargetState(float(t), q, dq, ddq, dddq, psi, dpsi, ddpsi, self.radius)


def target_of(scenario) -> Target | None:
    """The :class:`Target` of a scenario's ``[target]`` section, or None when it has none."""
    if scenario.target is None:
        return None
    return Target(scenario.target.kind, scenario.target.params["radius"], scenario.target.params)
