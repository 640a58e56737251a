"""The compiled body of the native hydrodynamics callback (see :mod:`harness.truth.native`), cached on disk by
numba. It reads the registry by the slots declared in :mod:`harness.truth.native_layout`.

A module of its own so that importing :mod:`harness.truth.native` does not import numba. Nothing in it depends on the
process: the registry's addresses are read from the external symbol ``cybership_native_slots`` and MuJoCo's
``mj_factorM`` is called by name, both resolved when the code is loaded (:func:`bind` sets the addresses), so numba's on-disk cache
(``cache=True``) holds for every later process and a second run does not compile again.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np
from llvmlite import binding as ll
from llvmlite import ir
from numba import carray, cfunc, njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from harness.truth.hydrodynamics import CONTACT_CAPACITY
from harness.truth.native_layout import (LAYOUT_ID, MAX_SIMS, NC, NCOEF, NF, NI, NW, TERMS, Coefficient, ContactField,
                                         Disturbance, FloatSlot, IntSlot, WaveNumber)
from harness.truth.thrusters_compiled import surge_relative, vessel_forces, vessel_tau


@njit(cache=True)
def compiled_layout():
    """:data:`harness.truth.native_layout.LAYOUT_ID` as the compiled (possibly cached) code has it."""
    return LAYOUT_ID


SLOTS = "cybership_native_slots"  # int64[3]: the addresses of the int registry, the float registry, the layout
_slots = (ctypes.c_int64 * 3)()


def _export() -> None:
    """Make the external symbols resolvable before anything is compiled or loaded from the cache (the ``cfunc``
    below is compiled, or loaded, when this module is imported)."""
    import mujoco

    ll.add_symbol(SLOTS, ctypes.addressof(_slots))
    ll.load_library_permanently(str(next(Path(mujoco.__file__).parent.glob("libmujoco.so*"))))


_export()


def bind(ireg_addr: int, freg_addr: int, layout_addr: int) -> None:
    """Point the compiled code at the registry (see :mod:`harness.truth.native`)."""
    _slots[0], _slots[1], _slots[2] = ireg_addr, freg_addr, layout_addr


@intrinsic
def as_pointer(typingctx, address):
    sig = types.voidptr(address)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], cgutils.voidptr_t)

    return sig, codegen


@intrinsic
def _slot(typingctx, k):
    """The k-th int64 of the external array ``cybership_native_slots``."""
    sig = types.int64(k)

    def codegen(context, builder, signature, args):
        module = builder.module
        ty = ir.ArrayType(ir.IntType(64), 3)
        gv = module.globals.get(SLOTS)
        if gv is None:
            gv = ir.GlobalVariable(module, ty, name=SLOTS)
            gv.linkage = "external"
        ptr = builder.gep(gv, [ir.Constant(ir.IntType(32), 0), builder.trunc(args[0], ir.IntType(32))])
        return builder.load(ptr)

    return sig, codegen


@intrinsic
def _factor_m(typingctx, m, d):
    """MuJoCo's ``mj_factorM(m, d)``, called by name (resolved in libmujoco when the code is loaded)."""
    sig = types.void(m, d)

    def codegen(context, builder, signature, args):
        ptr = cgutils.voidptr_t
        fnty = ir.FunctionType(ir.VoidType(), [ptr, ptr])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "mj_factorM")
        builder.call(fn, [builder.inttoptr(args[0], ptr), builder.inttoptr(args[1], ptr)])
        return context.get_dummy_value()

    return sig, codegen


@njit(cache=True, fastmath=False)
def _current(ireg, freg, e, t):
    """The ocean current's earth-frame velocity and acceleration at t: (V_x, V_y, dV_x/dt, dV_y/dt)."""
    vcx, vcy = freg[e, FloatSlot.CUR_X], freg[e, FloatSlot.CUR_Y]  # earth frame (see harness.truth.hydrodynamics)
    acx, acy = 0.0, 0.0  # its acceleration (a Gauss-Markov current's, from its spline)
    if ireg[e, IntSlot.CUR_PTR] != 0:  # the cubic Hermite spline of harness.truth.disturbances.GaussMarkovCurrent
        S = ireg[e, IntSlot.CUR_S]
        cs = carray(as_pointer(ireg[e, IntSlot.CUR_PTR]), (S, 4), np.float64)  # V_x, V_y, tangent_x, tangent_y
        period = freg[e, FloatSlot.CUR_PERIOD]
        x = min(max(t / period, 0.0), S - 1.0)  # held at the ends, as GaussMarkovCurrent._at
        k = int(np.floor(x))
        if k > S - 2:
            k = S - 2
        q = x - k
        h00, h10, h01, h11 = 2 * q**3 - 3 * q**2 + 1, q**3 - 2 * q**2 + q, -2 * q**3 + 3 * q**2, q**3 - q**2
        d00, d10, d01, d11 = 6 * q**2 - 6 * q, 3 * q**2 - 4 * q + 1, -6 * q**2 + 6 * q, 3 * q**2 - 2 * q
        vcx = h00 * cs[k, 0] + h10 * cs[k, 2] + h01 * cs[k + 1, 0] + h11 * cs[k + 1, 2]
        vcy = h00 * cs[k, 1] + h10 * cs[k, 3] + h01 * cs[k + 1, 1] + h11 * cs[k + 1, 3]
        acx = (d00 * cs[k, 0] + d10 * cs[k, 2] + d01 * cs[k + 1, 0] + d11 * cs[k + 1, 2]) / period
        acy = (d00 * cs[k, 1] + d10 * cs[k, 3] + d01 * cs[k + 1, 1] + d11 * cs[k + 1, 3]) / period
    return vcx, vcy, acx, acy


@njit(cache=True, fastmath=False)
def _row(ireg, d):
    """The registry row of the mjData at address d, or -1."""
    for k in range(MAX_SIMS):
        if ireg[k, IntSlot.D_PTR] == d:
            return k
    return -1


@njit(cache=True, fastmath=False)
def apply(m, d):
    ireg = carray(as_pointer(_slot(0)), (MAX_SIMS, NI), np.int64)
    freg = carray(as_pointer(_slot(1)), (MAX_SIMS, NF), np.float64)
    e = _row(ireg, d)
    if e < 0:
        return
    n = ireg[e, IntSlot.N]
    qpos = carray(as_pointer(ireg[e, IntSlot.QPOS]), (ireg[e, IntSlot.NQ],), np.float64)
    qvel = carray(as_pointer(ireg[e, IntSlot.QVEL]), (ireg[e, IntSlot.NV],), np.float64)
    qfrc = carray(as_pointer(ireg[e, IntSlot.QFRC]), (ireg[e, IntSlot.NV],), np.float64)
    M = carray(as_pointer(ireg[e, IntSlot.MBUF]), (ireg[e, IntSlot.NM],), np.float64)
    psi_idx = carray(as_pointer(ireg[e, IntSlot.PSI]), (n,), np.int64)
    dof = carray(as_pointer(ireg[e, IntSlot.DOF]), (n, 3), np.int64)
    mpos = carray(as_pointer(ireg[e, IntSlot.MPOS]), (6, n), np.int64)
    coef = carray(as_pointer(ireg[e, IntSlot.COEF]), (NCOEF,), np.float64)  # W (TERMS x 3), then Coefficient
    t = carray(as_pointer(d + ireg[e, IntSlot.TIME_OFF]), (1,), np.float64)[0]
    kind = ireg[e, IntSlot.DKIND]
    m11, m22 = coef[Coefficient.M11], coef[Coefficient.M22]
    m23, m33 = coef[Coefficient.M23], coef[Coefficient.M33]
    vcx, vcy, acx, acy = _current(ireg, freg, e, t)  # the ocean current, earth frame (see harness.truth.hydrodynamics)
    a11, a22, a32 = coef[Coefficient.A11], coef[Coefficient.A22], coef[Coefficient.A32]  # (a23 multiplies the yaw
    #                                                 part of [V_c_dot, 0]: zero)
    phi = np.empty(TERMS)
    thr = ireg[e, IntSlot.THR] != 0  # thrusters: their forces B f enter here (see harness.truth.fleet.add_thrusters)
    if thr:
        acts = carray(as_pointer(ireg[e, IntSlot.THR]), (n, 5), np.int64)
        act = carray(as_pointer(ireg[e, IntSlot.ACT]), (ireg[e, IntSlot.NACT],), np.float64)
        p = carray(as_pointer(ireg[e, IntSlot.THR_P]), (15,), np.float64)  # harness.truth.thrusters.NUMBERS
        B = carray(as_pointer(ireg[e, IntSlot.THR_B]), (3, 5), np.float64)
    for i in range(n):
        psi = qpos[psi_idx[i]]
        c, s = np.cos(psi), np.sin(psi)
        xd, yd, r = qvel[dof[i, 0]], qvel[dof[i, 1]], qvel[dof[i, 2]]
        u = c * (xd - vcx) + s * (yd - vcy)  # nu_r = R^T (eta_dot - [V_c, 0]): relative to the water
        v = -s * (xd - vcx) + c * (yd - vcy)
        au, av, ar = abs(u), abs(v), abs(r)
        phi[0] = u
        phi[1] = au * u
        phi[2] = u * u * u
        phi[3] = v
        phi[4] = av * v
        phi[5] = ar * v
        phi[6] = r
        phi[7] = av * r
        phi[8] = ar * r
        phi[9] = v * r
        phi[10] = r * r
        phi[11] = u * r
        phi[12] = u * v
        f0 = 0.0
        f1 = 0.0
        f2 = 0.0
        if ireg[e, IntSlot.TAU] != 0:
            tau = carray(as_pointer(ireg[e, IntSlot.TAU]), (n, 3), np.float64)
            f0 = tau[i, 0]
            f1 = tau[i, 1]
            f2 = tau[i, 2]
        if thr:  # harness.truth.thrusters.ThrusterForces.tau: B f of the actual n, delta at u_r
            u_r = surge_relative(psi, c * xd + s * yd, vcx, vcy)  # eq. (1): u = (R^T eta_dot)_x
            f0, f1, f2 = vessel_tau(vessel_forces(act[acts[i, 0]], act[acts[i, 1]], act[acts[i, 2]], act[acts[i, 3]],
                                                  act[acts[i, 4]], u_r, p), B)
        for k in range(TERMS):
            f0 += phi[k] * coef[3 * k]
            f1 += phi[k] * coef[3 * k + 1]
            f2 += phi[k] * coef[3 * k + 2]
        if acx != 0.0 or acy != 0.0:  # + M_A R^T [V_c_dot, 0]
            bx = c * acx + s * acy
            by = -s * acx + c * acy
            f0 += a11 * bx
            f1 += a22 * by
            f2 += a32 * by
        g0 = c * f0 - s * f1
        g1 = s * f0 + c * f1
        g2 = f2
        if kind == Disturbance.CONSTANT:
            dist = carray(as_pointer(ireg[e, IntSlot.DA]), (n, 3), np.float64)
            g0 += dist[i, 0]
            g1 += dist[i, 1]
            g2 += dist[i, 2]
        elif kind == Disturbance.SINUSOIDAL:
            K = ireg[e, IntSlot.DK]
            mean = carray(as_pointer(ireg[e, IntSlot.DA]), (n, 3), np.float64)
            amp = carray(as_pointer(ireg[e, IntSlot.DB]), (K, n, 3), np.float64)
            omega = carray(as_pointer(ireg[e, IntSlot.DC]), (K,), np.float64)
            phase = carray(as_pointer(ireg[e, IntSlot.DD]), (K, n, 3), np.float64)
            d0, d1, d2 = mean[i, 0], mean[i, 1], mean[i, 2]
            for k in range(K):
                d0 += amp[k, i, 0] * np.sin(omega[k] * t + phase[k, i, 0])
                d1 += amp[k, i, 1] * np.sin(omega[k] * t + phase[k, i, 1])
                d2 += amp[k, i, 2] * np.sin(omega[k] * t + phase[k, i, 2])
            g0 += d0
            g1 += d1
            g2 += d2
        elif kind == Disturbance.GAUSS_MARKOV:
            S = ireg[e, IntSlot.DK]
            samples = carray(as_pointer(ireg[e, IntSlot.DA]), (S, n, 3), np.float64)
            x = t / freg[e, FloatSlot.PERIOD]
            k = int(np.floor(x))
            if k < 0:
                k = 0
            if k > S - 2:
                k = S - 2
            frac = x - k
            g0 += samples[k, i, 0] + frac * (samples[k + 1, i, 0] - samples[k, i, 0])
            g1 += samples[k, i, 1] + frac * (samples[k + 1, i, 1] - samples[k, i, 1])
            g2 += samples[k, i, 2] + frac * (samples[k + 1, i, 2] - samples[k, i, 2])
        if ireg[e, IntSlot.WAV_PTR] != 0:  # harness.truth.waves.Waves.loads
            S = ireg[e, IntSlot.WAV_S]
            ws = carray(as_pointer(ireg[e, IntSlot.WAV_PTR]), (S, n, 2), np.float64)
            wp = carray(as_pointer(ireg[e, IntSlot.WAV_P]), (NW,), np.float64)
            x = min(max(t / freg[e, FloatSlot.WAV_PERIOD], 0.0), S - 1.0)
            k = int(np.floor(x))
            if k > S - 2:
                k = S - 2
            q = x - k
            y = ws[k, i, 0] + q * (ws[k + 1, i, 0] - ws[k, i, 0])
            yq = ws[k, i, 1] + q * (ws[k + 1, i, 1] - ws[k, i, 1])
            beta, length, beam = wp[WaveNumber.DIRECTION], wp[WaveNumber.LENGTH], wp[WaveNumber.BEAM]
            chi = beta - psi
            a = 0.5 * wp[WaveNumber.WAVENUMBER] * length * np.cos(chi)
            b = 0.5 * wp[WaveNumber.WAVENUMBER] * beam * np.sin(chi)
            gl = (np.sin(a) / a if a != 0.0 else 1.0) * (np.sin(b) / b if b != 0.0 else 1.0)
            X = wp[WaveNumber.K_X] * gl * np.cos(chi) * y
            Y = wp[WaveNumber.K_Y] * gl * np.sin(chi) * y
            drift = wp[WaveNumber.DRIFT_GAIN] * (length * abs(np.sin(chi)) + beam * abs(np.cos(chi))) * (y * y + yq * yq)
            g0 += c * X - s * Y + drift * np.cos(beta)
            g1 += s * X + c * Y + drift * np.sin(beta)
            g2 += wp[WaveNumber.K_N] * np.sin(2.0 * chi) * y
        qfrc[dof[i, 0]] += g0
        qfrc[dof[i, 1]] += g1
        qfrc[dof[i, 2]] += g2
        cc, ss = c * c, s * s
        M[mpos[0, i]] = m11 * cc + m22 * ss  # R M R^T, assigned (see harness.truth.hydrodynamics)
        M[mpos[1, i]] = (m11 - m22) * c * s
        M[mpos[2, i]] = m11 * ss + m22 * cc
        M[mpos[3, i]] = -m23 * s
        M[mpos[4, i]] = m23 * c
        M[mpos[5, i]] = m33
    _factor_m(m, d)
    layout = carray(as_pointer(_slot(2)), (NC,), np.int64)
    ncon = carray(as_pointer(d + layout[ContactField.NCON]), (1,), np.int32)[0]
    if ncon > 0:
        log = carray(as_pointer(ireg[e, IntSlot.CLOG]), (CONTACT_CAPACITY, 4), np.float64)
        count = carray(as_pointer(ireg[e, IntSlot.CCOUNT]), (1,), np.int64)
        base = carray(as_pointer(d + layout[ContactField.CONTACT]), (1,), np.int64)[0]
        k0 = count[0]
        for k in range(ncon):
            if k0 + k < CONTACT_CAPACITY:
                rec = base + k * layout[ContactField.SIZE]
                log[k0 + k, 0] = t
                log[k0 + k, 1] = carray(as_pointer(rec + layout[ContactField.GEOM1]), (1,), np.int32)[0]
                log[k0 + k, 2] = carray(as_pointer(rec + layout[ContactField.GEOM2]), (1,), np.int32)[0]
                log[k0 + k, 3] = carray(as_pointer(rec + layout[ContactField.DIST]), (1,), np.float64)[0]
        count[0] = k0 + ncon



@cfunc(types.void(types.intp, types.intp), cache=True)
def passive(m, d):
    apply(m, d)
