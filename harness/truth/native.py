"""Native-speed hydrodynamics: the same eq. (2) terms as :class:`harness.truth.hydrodynamics.Hydrodynamics`, compiled.

The passive callback is a numba ``cfunc`` (a C function, installed with ``mujoco.set_mjcb_passive``) that reads a
registry of the simulations registered here, finds the calling ``mjData`` in it and applies that simulation's
hydrodynamics, then calls MuJoCo's own ``mj_factorM``. Nothing is compiled at install time: numba compiles the
function once per process, at first use (about a second).

The registry's slots are declared in :mod:`harness.truth.native_layout`.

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

import numpy as np

from harness.truth.native_layout import (DISTURBANCE_KINDS, LAYOUT_ID, MAX_SIMS, NC, NF, NI, ContactField, Disturbance,
                                         FloatSlot, IntSlot, coefficients, wave_numbers)

_IREG = np.zeros((MAX_SIMS, NI), dtype=np.int64)  # a row per registered simulation: harness.truth.native_layout
_FREG = np.zeros((MAX_SIMS, NF), dtype=np.float64)
_KEEP: dict[int, tuple] = {}  # address -> (token, the arrays its row points into), kept alive while registered
_TOKENS = itertools.count(1)
_LAYOUT = np.full(NC, -1, dtype=np.int64)  # where mjData keeps its contacts (_find_contact_layout)
_compiled = None
_time_offset = None


def _build():
    """The compiled callback (compiled once, then loaded from numba's on-disk cache in later processes). Raises
    ImportError or another exception on failure (the numpy path is used then)."""
    from harness.truth import native_kernel

    if native_kernel.compiled_layout() != LAYOUT_ID:  # a cache compiled for another layout (native_layout)
        for compiled in (native_kernel.passive, native_kernel.apply, native_kernel.compiled_layout):
            try:  # so that the next process compiles afresh
                compiled._cache.flush()
            except Exception:
                pass
        raise RuntimeError("numba's cached native callback has another registry layout: the numpy path runs")
    native_kernel.bind(_IREG.ctypes.data, _FREG.ctypes.data, _LAYOUT.ctypes.data)
    return native_kernel.passive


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
    layout = np.full(NC, -1, dtype=np.int64)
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
    layout[ContactField.NCON], layout[ContactField.CONTACT] = ncon_candidates.pop(), ptr_candidates.pop()
    layout[ContactField.SIZE] = con.dist.strides[0]
    base = con.dist.ctypes.data
    layout[ContactField.DIST] = 0
    layout[ContactField.GEOM1], layout[ContactField.GEOM2] = con.geom1.ctypes.data - base, con.geom2.ctypes.data - base
    at = [int(x) for x in layout]
    for data in datas:  # read back through the offsets, as the callback will
        for box, sphere in configs:
            data.qpos[:] = 0.0
            data.qpos[3::7] = 1.0
            data.qpos[7], data.qpos[14], data.qpos[21] = box, 6.0, sphere
            mujoco.mj_forward(model, data)
            n = struct.unpack("<i", ctypes.string_at(data._address + at[ContactField.NCON], 4))[0]
            if n != data.ncon:
                return False
            ptr = struct.unpack("<Q", ctypes.string_at(data._address + at[ContactField.CONTACT], 8))[0]
            for k in range(n):
                rec = ptr + k * at[ContactField.SIZE]
                g1 = struct.unpack("<i", ctypes.string_at(rec + at[ContactField.GEOM1], 4))[0]
                g2 = struct.unpack("<i", ctypes.string_at(rec + at[ContactField.GEOM2], 4))[0]
                dist = struct.unpack("<d", ctypes.string_at(rec + at[ContactField.DIST], 8))[0]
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
        if _LAYOUT[ContactField.NCON] < 0 and not _find_contact_layout(_time_offset):
            return None
    except Exception:  # numba missing or failing to compile: the numpy path stays
        return None
    dist = hydro.disturbance
    kind_name = type(dist).__name__
    kind = DISTURBANCE_KINDS.get(kind_name, Disturbance.NONE if dist is None else -1)
    if kind < 0:
        return None
    _forget(data._address)  # a row left by an MjData that was dropped unclosed at this address: stale
    free = np.flatnonzero(_IREG[:, IntSlot.D_PTR] == 0)
    if len(free) == 0:
        return None
    e = int(free[0])
    n = len(hydro._psi)
    keep = [
        np.ascontiguousarray(hydro._psi, dtype=np.int64),
        np.ascontiguousarray(hydro._dof, dtype=np.int64),
        np.ascontiguousarray(hydro._mpos, dtype=np.int64),
        coefficients(hydro._W, hydro._m11, hydro._m22, hydro._m23, hydro._m33, hydro._ma),
        hydro,  # its tau and contact log are written through their addresses
    ]
    row = np.zeros(NI, dtype=np.int64)
    row[IntSlot.N] = n
    row[IntSlot.QPOS], row[IntSlot.QVEL] = data.qpos.ctypes.data, data.qvel.ctypes.data
    row[IntSlot.QFRC], row[IntSlot.MBUF] = data.qfrc_passive.ctypes.data, data.M.ctypes.data
    row[IntSlot.PSI], row[IntSlot.DOF], row[IntSlot.MPOS], row[IntSlot.COEF] = (a.ctypes.data for a in keep[:4])
    row[IntSlot.TIME_OFF] = _time_offset
    row[IntSlot.CLOG], row[IntSlot.CCOUNT] = hydro.contact_log.ctypes.data, hydro.contact_count.ctypes.data
    row[IntSlot.DKIND] = kind
    row[IntSlot.NQ], row[IntSlot.NV], row[IntSlot.NM] = model.nq, model.nv, len(data.M)
    if hydro.apply_tau:
        row[IntSlot.TAU] = hydro.tau.ctypes.data  # updated in place by Simulation.apply
    if kind == Disturbance.CONSTANT:
        keep.append(np.ascontiguousarray(dist.value, dtype=np.float64))
        row[IntSlot.DA] = keep[-1].ctypes.data
    elif kind == Disturbance.SINUSOIDAL:
        arrays = [np.ascontiguousarray(a, dtype=np.float64) for a in (dist.mean, dist.amplitude, dist.omega, dist.phase)]
        keep += arrays
        row[IntSlot.DA], row[IntSlot.DB], row[IntSlot.DC], row[IntSlot.DD] = (a.ctypes.data for a in arrays)
        row[IntSlot.DK] = len(dist.omega)
    elif kind == Disturbance.GAUSS_MARKOV:
        keep.append(np.ascontiguousarray(dist.samples, dtype=np.float64))
        row[IntSlot.DA] = keep[-1].ctypes.data
        row[IntSlot.DK] = len(dist.samples)
        _FREG[e, FloatSlot.PERIOD] = dist.period
    current = hydro.current
    _FREG[e, FloatSlot.CUR_X] = _FREG[e, FloatSlot.CUR_Y] = _FREG[e, FloatSlot.CUR_PERIOD] = 0.0
    if type(current).__name__ == "ConstantCurrent":
        _FREG[e, FloatSlot.CUR_X], _FREG[e, FloatSlot.CUR_Y] = current.value
    elif type(current).__name__ == "GaussMarkovCurrent":
        keep.append(np.ascontiguousarray(np.concatenate([current.samples, current.tangents], axis=1),
                                         dtype=np.float64))  # (S, 4): V_x, V_y, and their tangents
        row[IntSlot.CUR_PTR], row[IntSlot.CUR_S] = keep[-1].ctypes.data, len(current.samples)
        _FREG[e, FloatSlot.CUR_PERIOD] = current.period
    elif current is not None:
        return None  # a current the compiled callback does not know: the numpy path
    waves = hydro.waves
    _FREG[e, FloatSlot.WAV_PERIOD] = 0.0
    if waves is not None:
        samples = np.ascontiguousarray(waves.samples, dtype=np.float64)
        numbers = wave_numbers(waves)
        keep += [samples, numbers]
        row[IntSlot.WAV_PTR], row[IntSlot.WAV_S] = samples.ctypes.data, len(samples)
        row[IntSlot.WAV_P] = numbers.ctypes.data
        _FREG[e, FloatSlot.WAV_PERIOD] = waves.period
    forces = getattr(hydro, "thruster_forces", None)
    if forces is not None:  # the fleet's thrusters (harness.truth.thrusters.ThrusterForces): the same table, compiled
        from harness.truth.thrusters import numbers as thruster_numbers

        acts = np.ascontiguousarray(forces.act, dtype=np.int64)  # (N, 5) activation addresses
        numbers = thruster_numbers(forces.params)  # harness.truth.thrusters.NUMBERS
        B = np.ascontiguousarray(forces.B, dtype=np.float64)
        keep += [acts, numbers, B]
        row[IntSlot.THR], row[IntSlot.THR_P], row[IntSlot.THR_B] = acts.ctypes.data, numbers.ctypes.data, B.ctypes.data
        row[IntSlot.ACT], row[IntSlot.NACT] = data.act.ctypes.data, model.na
    row[IntSlot.D_PTR] = data._address  # last: the row becomes visible to the callback only when complete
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
    _IREG[_IREG[:, IntSlot.D_PTR] == address] = 0
    _KEEP.pop(address, None)


def unregister(data) -> None:
    _forget(data._address)
