"""Gaussian RBF network for the unknown part g_i of eq. (4), the approximator phi_i^T varphi_i of Section II-C.

What it approximates: with M and C known and kappa(nu) the known part of the damping, g_i = R^T d - D(nu) nu -
kappa(nu) is the unknown nonlinear damping plus the disturbance. Its input is Z = nu / velocity_scale (normalised
body velocity): the damping depends on nu only, and adding eta would multiply the grid for a disturbance that the
robust term and sigma-modification already bound.

The paper writes phi_i^T varphi_i with a weight *vector*; a 3-vector output needs a weight *matrix*
(``../NOTES`` point 6): here W_hat in R^{l x 3}, the output W_hat^T S(Z) and the update (eq. 35)
W_hat_dot = Gamma (S(Z) (M^-1 z2)^T - sigma W_hat), integrated exactly over each control period.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RBFNetwork:
    """S(Z) = exp(-||Z - mu_k||^2 / width^2), k = 1..l, with the centres mu_k on a grid over [-1, 1]^3."""

    centres: np.ndarray  # (l, 3)
    width: float
    velocity_scale: np.ndarray  # (3,) m/s, m/s, rad/s
    axis: np.ndarray | None = None  # (p,): the grid's values on each axis, when the centres are axis^3 (grid())

    @classmethod
    def grid(cls, per_axis: int, width: float, velocity_scale) -> "RBFNetwork":
        axis = np.linspace(-1.0, 1.0, per_axis) if per_axis > 1 else np.zeros(1)
        centres = np.array(list(itertools.product(axis, axis, axis)))
        return cls(centres, float(width), np.asarray(velocity_scale, float), axis)

    @property
    def size(self) -> int:
        return len(self.centres)

    def basis(self, nu: np.ndarray) -> np.ndarray:
        """S(Z) for nu (N, 3): (N, l).

        On a grid the Gaussian factors by axis, exp(-||Z - mu||^2 / w^2) = prod_a exp(-(Z_a - mu_a)^2 / w^2), so
        S is the outer product of three (N, p) factors: 3p exponentials per vessel instead of p^3. Equal to the
        direct formula to rounding (tests/test_region_tracking.py).
        """
        if self.axis is None:
            return self.direct_basis(nu)
        z = nu / self.velocity_scale
        f = np.exp(-((z[:, :, None] - self.axis[None, None, :]) ** 2) / self.width**2)  # (N, 3, p)
        p = len(self.axis)
        return (f[:, 0, :, None, None] * f[:, 1, None, :, None] * f[:, 2, None, None, :]).reshape(len(z), p**3)

    def direct_basis(self, nu: np.ndarray) -> np.ndarray:
        """S(Z) from the centres one by one: the definition, and the reference for :meth:`basis`."""
        z = nu / self.velocity_scale
        d2 = ((z[:, None, :] - self.centres[None, :, :]) ** 2).sum(axis=2)
        return np.exp(-d2 / self.width**2)


def adapt(W: np.ndarray, S: np.ndarray, y: np.ndarray, gamma: float, sigma: float, h: float, *,
          out: np.ndarray | None = None) -> np.ndarray:
    """W_hat after h seconds of eq. (35), W_dot = gamma (S y^T - sigma W), with S, y held: the exact solution.

    W (N, l, 3), S (N, l), y = M^-1 z2 (N, 3). ``out=W`` updates W in place (no (N, l, 3) temporaries).
    """
    if sigma == 0.0:
        decay, gain = 1.0, gamma * h
    else:
        decay = np.exp(-gamma * sigma * h)
        gain = (1.0 - decay) / sigma
    out = np.multiply(W, decay, out=out)
    out += (gain * S)[:, :, None] * y[:, None, :]
    return out
