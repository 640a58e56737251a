"""Native-speed hydrodynamics: the same eq. (2) terms as :class:`harness.hydrodynamics.Hydrodynamics`, compiled.

The passive callback is a numba ``cfunc`` (a C function, installed with ``mujoco.set_mjcb_passive``) that reads a
registry of the simulations registered here, finds the calling ``mjData`` in it and applies that simulation's
hydrodynamics, then calls MuJoCo's own ``mj_factorM``. Nothing is compiled at install time: numba compiles the
function once per process, at first use (about a second).

What it assumes about MuJoCo, and how each assumption is checked at run time, before the first step:

* the arrays ``qpos``, ``qvel``, ``qfrc_passive`` and ``M`` of an ``MjData`` keep their addresses for its life
  (MuJoCo allocates them once); the addresses come from the Python bindings, not from struct offsets;
* ``mjData.time`` is found by writing three distinct values through the bindings and locating the one offset that
  holds each of them, scanning the struct in small blocks; no offset is assumed;
* the native path gives the same generalised forces and mass matrix as the numpy path (the reference) on the
  simulation's own initial state, to 1e-12.

If numba is missing or any check fails, :func:`native_handler` returns None and the numpy path is used instead
(``Simulation.hydrodynamics_backend`` says which one runs).
"""

from __future__ import annotations

import ctypes
import itertools
import struct
import weakref
from pathlib import Path

import numpy as np

MAX_SIMS = 256
NI, NF = 24, 8  # int and float slots per registered simulation
_IREG = np.zeros((MAX_SIMS, NI), dtype=np.int64)
_FREG = np.zeros((MAX_SIMS, NF), dtype=np.float64)
_KEEP: dict[int, tuple] = {}  # address -> (token, the arrays its row points into), kept alive while registered
_TOKENS = itertools.count(1)
_LAYOUT = np.full(6, -1, dtype=np.int64)  # offsets of mjData's contacts, found by _find_contact_layout
_compiled = None
_time_offset = None

# int slots
D_PTR, N, QPOS, QVEL, QFRC, MBUF, PSI, DOF, MPOS, COEF, TIME_OFF, DKIND, DA, DB, DC, DD, DK = range(17)
CLOG, CCOUNT = 22, 23  # (after DK + 1..3: nq, nv, len(M)) addresses of the contact log (CAPACITY, 4) and its count (see harness.hydrodynamics)
TAU = 21  # address of the body-frame tau (N, 3) applied in the callback, or 0
NCON_OFF, CON_OFF, CON_SIZE, CON_G1, CON_G2, CON_DIST = 0, 1, 2, 3, 4, 5  # where mjData keeps its contacts
# float slots
PERIOD = 0
KINDS = {"none": 0, "constant": 1, "sinusoidal": 2, "gauss_markov": 3}


def _build():
    """Compile the callback (once per process). Returns the cfunc, or raises ImportError/other on failure."""
    import mujoco
    from numba import carray, cfunc, njit, types
    from numba.core import cgutils
    from numba.extending import intrinsic

    @intrinsic
    def as_pointer(typingctx, address):
        sig = types.voidptr(address)

        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], cgutils.voidptr_t)

        return sig, codegen

    from harness.hydrodynamics import CONTACT_CAPACITY

    lib = ctypes.CDLL(str(next(Path(mujoco.__file__).parent.glob("libmujoco.so*"))))
    factor_m = lib.mj_factorM
    factor_m.argtypes = (ctypes.c_ssize_t, ctypes.c_ssize_t)
    factor_m.restype = None
    ireg_addr, freg_addr, layout_addr = _IREG.ctypes.data, _FREG.ctypes.data, _LAYOUT.ctypes.data

    @njit(cache=False, fastmath=False)
    def apply(m, d):
        ireg = carray(as_pointer(ireg_addr), (MAX_SIMS, NI), np.int64)
        freg = carray(as_pointer(freg_addr), (MAX_SIMS, NF), np.float64)
        e = -1
        for k in range(MAX_SIMS):
            if ireg[k, D_PTR] == d:
                e = k
                break
        if e < 0:
            return
        n = ireg[e, N]
        qpos = carray(as_pointer(ireg[e, QPOS]), (ireg[e, DK + 1],), np.float64)
        qvel = carray(as_pointer(ireg[e, QVEL]), (ireg[e, DK + 2],), np.float64)
        qfrc = carray(as_pointer(ireg[e, QFRC]), (ireg[e, DK + 2],), np.float64)
        M = carray(as_pointer(ireg[e, MBUF]), (ireg[e, DK + 3],), np.float64)
        psi_idx = carray(as_pointer(ireg[e, PSI]), (n,), np.int64)
        dof = carray(as_pointer(ireg[e, DOF]), (n, 3), np.int64)
        mpos = carray(as_pointer(ireg[e, MPOS]), (6, n), np.int64)
        coef = carray(as_pointer(ireg[e, COEF]), (43,), np.float64)  # W (13 x 3), a11, a22, a23, a33
        t = carray(as_pointer(d + ireg[e, TIME_OFF]), (1,), np.float64)[0]
        kind = ireg[e, DKIND]
        m11, m22, m23, m33 = coef[39], coef[40], coef[41], coef[42]
        phi = np.empty(13)
        for i in range(n):
            psi = qpos[psi_idx[i]]
            c, s = np.cos(psi), np.sin(psi)
            xd, yd, r = qvel[dof[i, 0]], qvel[dof[i, 1]], qvel[dof[i, 2]]
            u = c * xd + s * yd
            v = -s * xd + c * yd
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
            if ireg[e, TAU] != 0:
                tau = carray(as_pointer(ireg[e, TAU]), (n, 3), np.float64)
                f0 = tau[i, 0]
                f1 = tau[i, 1]
                f2 = tau[i, 2]
            for k in range(13):
                f0 += phi[k] * coef[3 * k]
                f1 += phi[k] * coef[3 * k + 1]
                f2 += phi[k] * coef[3 * k + 2]
            g0 = c * f0 - s * f1
            g1 = s * f0 + c * f1
            g2 = f2
            if kind == 1:
                dist = carray(as_pointer(ireg[e, DA]), (n, 3), np.float64)
                g0 += dist[i, 0]
                g1 += dist[i, 1]
                g2 += dist[i, 2]
            elif kind == 2:
                K = ireg[e, DK]
                mean = carray(as_pointer(ireg[e, DA]), (n, 3), np.float64)
                amp = carray(as_pointer(ireg[e, DB]), (K, n, 3), np.float64)
                omega = carray(as_pointer(ireg[e, DC]), (K,), np.float64)
                phase = carray(as_pointer(ireg[e, DD]), (K, n, 3), np.float64)
                d0, d1, d2 = mean[i, 0], mean[i, 1], mean[i, 2]
                for k in range(K):
                    d0 += amp[k, i, 0] * np.sin(omega[k] * t + phase[k, i, 0])
                    d1 += amp[k, i, 1] * np.sin(omega[k] * t + phase[k, i, 1])
                    d2 += amp[k, i, 2] * np.sin(omega[k] * t + phase[k, i, 2])
                g0 += d0
                g1 += d1
                g2 += d2
            elif kind == 3:
                S = ireg[e, DK]
                samples = carray(as_pointer(ireg[e, DA]), (S, n, 3), np.float64)
                x = t / freg[e, PERIOD]
                k = int(np.floor(x))
                if k < 0:
                    k = 0
                if k > S - 2:
                    k = S - 2
                frac = x - k
                g0 += samples[k, i, 0] + frac * (samples[k + 1, i, 0] - samples[k, i, 0])
                g1 += samples[k, i, 1] + frac * (samples[k + 1, i, 1] - samples[k, i, 1])
                g2 += samples[k, i, 2] + frac * (samples[k + 1, i, 2] - samples[k, i, 2])
            qfrc[dof[i, 0]] += g0
            qfrc[dof[i, 1]] += g1
            qfrc[dof[i, 2]] += g2
            cc, ss = c * c, s * s
            M[mpos[0, i]] = m11 * cc + m22 * ss  # R M R^T, assigned (see harness.hydrodynamics)
            M[mpos[1, i]] = (m11 - m22) * c * s
            M[mpos[2, i]] = m11 * ss + m22 * cc
            M[mpos[3, i]] = -m23 * s
            M[mpos[4, i]] = m23 * c
            M[mpos[5, i]] = m33
        factor_m(m, d)
        layout = carray(as_pointer(layout_addr), (6,), np.int64)
        ncon = carray(as_pointer(d + layout[NCON_OFF]), (1,), np.int32)[0]
        if ncon > 0:
            log = carray(as_pointer(ireg[e, CLOG]), (CONTACT_CAPACITY, 4), np.float64)
            count = carray(as_pointer(ireg[e, CCOUNT]), (1,), np.int64)
            base = carray(as_pointer(d + layout[CON_OFF]), (1,), np.int64)[0]
            k0 = count[0]
            for k in range(ncon):
                if k0 + k < CONTACT_CAPACITY:
                    rec = base + k * layout[CON_SIZE]
                    log[k0 + k, 0] = t
                    log[k0 + k, 1] = carray(as_pointer(rec + layout[CON_G1]), (1,), np.int32)[0]
                    log[k0 + k, 2] = carray(as_pointer(rec + layout[CON_G2]), (1,), np.int32)[0]
                    log[k0 + k, 3] = carray(as_pointer(rec + layout[CON_DIST]), (1,), np.float64)[0]
            count[0] = k0 + ncon

    @cfunc(types.void(types.intp, types.intp))
    def passive(m, d):
        apply(m, d)

    return passive


def _find_time_offset(data) -> int | None:
    """Offset of mjData.time in the struct, found by writing known values through the bindings (see module doc)."""
    saved = data.time
    try:
        probes = (8765.4321987, -1234.0009876, 3.0e-7 + 0.123456789)
        data.time = probes[0]
        pattern = struct.pack("<d", probes[0])
        block, limit, offset, found = 512, 1 << 21, 0, None
        while offset < limit and found is None:
            chunk = ctypes.string_at(data._address + offset, block + 8)
            k = chunk.find(pattern)
            while k >= 0 and found is None:
                if (offset + k) % 8 == 0:
                    found = offset + k
                else:
                    k = chunk.find(pattern, k + 1)
            offset += block
        if found is None:
            return None
        for value in probes[1:]:
            data.time = value
            if struct.unpack("<d", ctypes.string_at(data._address + found, 8))[0] != value:
                return None
        return found
    finally:
        data.time = saved


_PROBE_XML = """<mujoco><option gravity="0 0 0"/><worldbody>
  <body><freejoint/><geom type="box" size=".5 .1 .05"/></body>
  <body pos="3 0 0"><freejoint/><geom type="box" size=".5 .1 .05"/></body>
  <body pos="6 0 0"><freejoint/><geom type="sphere" size=".2"/></body>
  <body pos="9 0 0"><freejoint/><geom type="sphere" size=".2"/></body>
</worldbody></mujoco>"""


TAIL = 1024  # bytes of mjData after ``time`` searched for pointers: qvel sits 48 in, contact 840 (the struct ends at
# 1472 in MuJoCo 4.0.1); a layout beyond this is not found, and the numpy path is used


def _find_contact_layout(time_offset: int) -> bool:
    """Locate, in the mjData struct, ``ncon`` and the pointer to the contact array, and the fields of one mjContact.

    Nothing is assumed: on a probe model whose bodies are placed to give several contact counts (0 to 5), ``ncon``
    is the one int32 offset (before ``time``) that holds each count; the contact pointer is the one 8-byte field after
    ``time`` and after the ``qvel`` pointer (found the same way; ``qpos`` shares its address with ``buffer``) that holds
    the address of the array the bindings show (``data.contact``), in two MjData (``arena``, declared before the state
    arrays, points there too). The size of an mjContact and
    the offsets of geom1, geom2 and dist in it come from the strides of the bindings' views. Then the contacts read
    through these offsets must equal the bindings' for every configuration. False (use numpy) if anything fails.
    """
    import mujoco

    model = mujoco.MjModel.from_xml_string(_PROBE_XML)
    datas = [mujoco.MjData(model), mujoco.MjData(model)]
    layout = np.full(6, -1, dtype=np.int64)
    ncon_candidates, ptr_candidates, qpos_candidates = None, None, None
    configs = [(0.9, 9.3), (3.0, 9.3), (0.9, 12.0), (3.0, 12.0), (0.95, 9.35)]
    for data in datas:
        for box, sphere in configs:
            data.qpos[:] = 0.0
            data.qpos[3::7] = 1.0
            data.qpos[7], data.qpos[14], data.qpos[21] = box, 6.0, sphere
            mujoco.mj_forward(model, data)
            head = np.frombuffer(ctypes.string_at(data._address, time_offset), dtype=np.int32)
            hits = set((np.flatnonzero(head == data.ncon) * 4).tolist())
            ncon_candidates = hits if ncon_candidates is None else ncon_candidates & hits
            tail = np.frombuffer(ctypes.string_at(data._address + time_offset, TAIL), dtype=np.uint64)
            hits = set((np.flatnonzero(tail == data.qvel.ctypes.data) * 8 + time_offset).tolist())
            qpos_candidates = hits if qpos_candidates is None else qpos_candidates & hits  # (the qvel pointer)
            if data.ncon:
                hits = set((np.flatnonzero(tail == data.contact.dist.ctypes.data) * 8 + time_offset).tolist())
                ptr_candidates = hits if ptr_candidates is None else ptr_candidates & hits
    if not ncon_candidates or len(ncon_candidates) != 1 or not qpos_candidates or len(qpos_candidates) != 1:
        return False
    qpos_field = qpos_candidates.pop()
    ptr_candidates = {c for c in (ptr_candidates or ()) if c > qpos_field}
    if len(ptr_candidates) != 1:
        return False
    con = datas[0].contact
    layout[NCON_OFF], layout[CON_OFF] = ncon_candidates.pop(), ptr_candidates.pop()
    layout[CON_SIZE] = con.dist.strides[0]
    base = con.dist.ctypes.data
    layout[CON_DIST], layout[CON_G1], layout[CON_G2] = 0, con.geom1.ctypes.data - base, con.geom2.ctypes.data - base
    at = [int(x) for x in layout]
    for data in datas:  # read back through the offsets, as the callback will
        for box, sphere in configs:
            data.qpos[:] = 0.0
            data.qpos[3::7] = 1.0
            data.qpos[7], data.qpos[14], data.qpos[21] = box, 6.0, sphere
            mujoco.mj_forward(model, data)
            n = struct.unpack("<i", ctypes.string_at(data._address + at[NCON_OFF], 4))[0]
            if n != data.ncon:
                return False
            ptr = struct.unpack("<Q", ctypes.string_at(data._address + at[CON_OFF], 8))[0]
            for k in range(n):
                rec = ptr + k * at[CON_SIZE]
                g1, g2 = struct.unpack("<ii", ctypes.string_at(rec + at[CON_G1], 4) + ctypes.string_at(rec + at[CON_G2], 4))
                dist = struct.unpack("<d", ctypes.string_at(rec + at[CON_DIST], 8))[0]
                if (g1, g2, dist) != (data.contact.geom1[k], data.contact.geom2[k], data.contact.dist[k]):
                    return False
    _LAYOUT[:] = layout
    return True


def native_handler(model, data, hydro) -> object | None:
    """Register ``data`` for the native callback. Returns the ctypes callback to install, or None (use numpy)."""
    global _compiled, _time_offset
    try:
        if _compiled is None:
            _compiled = _build()
        if _time_offset is None:
            _time_offset = _find_time_offset(data)
        if _time_offset is None:
            return None
        if _LAYOUT[0] < 0 and not _find_contact_layout(_time_offset):
            return None
    except Exception:  # numba missing or failing to compile: the numpy path stays
        return None
    dist = hydro.disturbance
    kind_name = type(dist).__name__
    kind = {"NoDisturbance": 0, "ConstantDisturbance": 1, "SinusoidalDisturbance": 2, "GaussMarkovDisturbance": 3}.get(
        kind_name, 0 if dist is None else -1)
    if kind < 0:
        return None
    _forget(data._address)  # a row left by an MjData that was dropped unclosed at this address: stale
    free = np.flatnonzero(_IREG[:, D_PTR] == 0)
    if len(free) == 0:
        return None
    e = int(free[0])
    n = len(hydro._psi)
    keep = [
        np.ascontiguousarray(hydro._psi, dtype=np.int64),
        np.ascontiguousarray(hydro._dof, dtype=np.int64),
        np.ascontiguousarray(hydro._mpos, dtype=np.int64),
        np.concatenate([hydro._W.ravel(), [hydro._m11, hydro._m22, hydro._m23, hydro._m33]]).astype(np.float64),
        hydro,  # its tau and contact log are written through their addresses
    ]
    row = np.zeros(NI, dtype=np.int64)
    row[N] = n
    row[QPOS], row[QVEL], row[QFRC], row[MBUF] = (data.qpos.ctypes.data, data.qvel.ctypes.data,
                                                  data.qfrc_passive.ctypes.data, data.M.ctypes.data)
    row[PSI], row[DOF], row[MPOS], row[COEF] = (a.ctypes.data for a in keep[:4])
    row[TIME_OFF] = _time_offset
    row[CLOG], row[CCOUNT] = hydro.contact_log.ctypes.data, hydro.contact_count.ctypes.data
    row[DKIND] = kind
    row[DK + 1], row[DK + 2], row[DK + 3] = model.nq, model.nv, len(data.M)
    if hydro.apply_tau:
        row[TAU] = hydro.tau.ctypes.data  # updated in place by Simulation.apply
    if kind == 1:
        keep.append(np.ascontiguousarray(dist.value, dtype=np.float64))
        row[DA] = keep[-1].ctypes.data
    elif kind == 2:
        arrays = [np.ascontiguousarray(a, dtype=np.float64) for a in (dist.mean, dist.amplitude, dist.omega, dist.phase)]
        keep += arrays
        row[DA], row[DB], row[DC], row[DD] = (a.ctypes.data for a in arrays)
        row[DK] = len(dist.omega)
    elif kind == 3:
        keep.append(np.ascontiguousarray(dist.samples, dtype=np.float64))
        row[DA] = keep[-1].ctypes.data
        row[DK] = len(dist.samples)
        _FREG[e, PERIOD] = dist.period
    row[D_PTR] = data._address  # last: the row becomes visible to the callback only when complete
    _IREG[e] = row
    token = next(_TOKENS)
    _KEEP[data._address] = (token, keep)
    weakref.finalize(data, _forget, data._address, token)  # an MjData dropped without close() takes its row along
    return _compiled.ctypes


def _forget(address: int, token: int | None = None) -> None:
    """Clear the row of ``address`` (only if it is still registration ``token``, when one is given)."""
    kept = _KEEP.get(address)
    if token is not None and (kept is None or kept[0] != token):
        return  # the address was registered again since: that row is not ours to clear
    _IREG[_IREG[:, D_PTR] == address] = 0
    _KEEP.pop(address, None)


def unregister(data) -> None:
    _forget(data._address)
