"""The fleet's state read from MuJoCo, compiled (numba, cached on disk): eta and nu from qpos and qvel (eq. (1)),
and the finiteness and warning checks of every step. Tested against numpy in ``tests/test_kernels.py``."""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def fleet_state(qpos, qvel, qidx, dof, eta, nu, bad):
    """eta (N, 3) and nu = R(psi)^T eta_dot (N, 3) (eq. (1)) from MuJoCo's qpos and qvel (the same formula as
    :func:`harness.truth.kinematics.to_body`), written into ``eta`` and ``nu``; the 0-based vessels whose eta or nu is not
    finite go into ``bad``, and their number is returned."""
    n = qidx.shape[0]
    count = 0
    for i in range(n):
        for c in range(3):
            eta[i, c] = qpos[qidx[i, c]]
        psi = eta[i, 2]
        c_, s_ = np.cos(psi), np.sin(psi)
        x, y = qvel[dof[i, 0]], qvel[dof[i, 1]]
        nu[i, 0] = c_ * x + s_ * y
        nu[i, 1] = -s_ * x + c_ * y
        nu[i, 2] = qvel[dof[i, 2]]
        finite = True
        for c in range(3):
            if not (math.isfinite(eta[i, c]) and math.isfinite(nu[i, c])):
                finite = False
        if not finite:
            bad[count] = i
            count += 1
    return count


@njit(cache=True)
def all_finite(a):
    """Whether every element of the 2-D array ``a`` is finite."""
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            if not math.isfinite(a[i, j]):
                return False
    return True


@njit(cache=True)
def any_nonzero(a):
    """Whether any element of the 1-D array ``a`` is not zero (MuJoCo's warning counters)."""
    for i in range(a.shape[0]):
        if a[i] != 0:
            return True
    return False
