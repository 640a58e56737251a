"""Eq. (1) of Sun & Ge (2014), eta_dot = R(psi) nu: the rotation between a vessel's body frame and the earth frame.

The harness's one place for R(psi) (the controllers have their own, in :mod:`controllers.base`, since they import
nothing of the harness; the compiled callback in :mod:`harness.truth.native_kernel` and the state read in
:func:`harness.truth.state.fleet_state` write it out in their loops). ``c`` and ``s``
are cos(psi) and sin(psi), broadcast against the leading axes of ``v``; the last axis of ``v`` holds x, y and,
when it has a third entry, the yaw component, which the rotation leaves as it is.
"""

from __future__ import annotations

import numpy as np


def to_earth(c, s, v: np.ndarray) -> np.ndarray:
    """R(psi) v: body-frame v (..., 2 or 3) in the earth frame, e.g. eta_dot = R nu, or a generalised force R f."""
    x, y = v[..., 0], v[..., 1]
    out = np.empty(np.broadcast(c, x).shape + (v.shape[-1],))
    out[..., 0] = c * x - s * y
    out[..., 1] = s * x + c * y
    if v.shape[-1] == 3:
        out[..., 2] = v[..., 2]
    return out


def to_body(c, s, v: np.ndarray) -> np.ndarray:
    """R(psi)^T v: earth-frame v (..., 2 or 3) in the body frame, e.g. nu = R^T eta_dot."""
    x, y = v[..., 0], v[..., 1]
    out = np.empty(np.broadcast(c, x).shape + (v.shape[-1],))
    out[..., 0] = c * x + s * y
    out[..., 1] = -s * x + c * y
    if v.shape[-1] == 3:
        out[..., 2] = v[..., 2]
    return out
