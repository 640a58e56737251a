"""The native callback's registry, declared once: the slots of a registered simulation's row, by name.

:mod:`harness.truth.native` writes a row per registered ``mjData``; the compiled callback
(:mod:`harness.truth.native_kernel`) reads it. Both take the slot numbers from the enumerations here, whose values
follow from the order of declaration (0, 1, 2, ...): no slot is numbered by hand, and a slot added anywhere
renumbers the rest consistently for both sides.

numba freezes these values into the code it caches, and invalidates its cache only when the kernel's own file
changes. :data:`LAYOUT_ID` is a fingerprint of the whole declaration; the kernel returns it as compiled
(``native_kernel.compiled_layout``), and :mod:`harness.truth.native` refuses a cache compiled for another layout
(the numpy path runs, and the next process compiles afresh).
"""

from __future__ import annotations

import zlib
from enum import IntEnum, auto

import numpy as np

from harness.truth.hydrodynamics import CONTACT_CAPACITY, FEATURES

MAX_SIMS = 256  # rows: simulations registered at once in a process


class _InOrder(IntEnum):
    @staticmethod
    def _generate_next_value_(name, start, count, last_values):
        return count  # 0, 1, 2, ... in the order of declaration


class IntSlot(_InOrder):
    """The int64 slots of a row: addresses (of arrays the row's owner keeps alive), sizes and kinds."""

    D_PTR = auto()  # the address of the mjData (0: a free row)
    N = auto()  # vessels
    NQ = auto()  # model.nq
    NV = auto()  # model.nv
    NM = auto()  # len(mjData.M), the CSR mass matrix
    QPOS = auto()  # mjData.qpos
    QVEL = auto()  # mjData.qvel
    QFRC = auto()  # mjData.qfrc_passive
    MBUF = auto()  # mjData.M
    PSI = auto()  # (N,) the qpos index of each vessel's heading
    DOF = auto()  # (N, 3) the dof indices of x, y, yaw
    MPOS = auto()  # (6, N) where each vessel's 3x3 block of R M R^T sits in mjData.M
    COEF = auto()  # (NCOEF,) W (TERMS x 3), then the Coefficient entries (coefficients())
    TIME_OFF = auto()  # the byte offset of mjData.time (found at run time)
    TAU = auto()  # (N, 3) the body-frame tau applied in the callback (physics.actuation = "callback"), or 0
    CLOG = auto()  # (CONTACT_CAPACITY, 4) the contact log: t, geom1, geom2, dist
    CCOUNT = auto()  # (1,) rows of the contact log in use
    DKIND = auto()  # the disturbance model (Disturbance)
    DA = auto()  # the disturbance's arrays: constant (N, 3); sinusoidal mean (N, 3); gauss_markov samples (S, N, 3)
    DB = auto()  # sinusoidal: amplitude (K, N, 3)
    DC = auto()  # sinusoidal: omega (K,)
    DD = auto()  # sinusoidal: phase (K, N, 3)
    DK = auto()  # sinusoidal: K components; gauss_markov: S samples
    CUR_PTR = auto()  # a Gauss-Markov current's samples and tangents (S, 4), or 0
    CUR_S = auto()  # its S
    THR = auto()  # thrusters: (N, 5) the activation addresses of each vessel's [n1, n2, n3, delta1, delta2], or 0
    ACT = auto()  # thrusters: mjData.act
    NACT = auto()  # thrusters: model.na
    THR_P = auto()  # thrusters: the maps' numbers (harness.truth.thrusters.NUMBERS)
    THR_B = auto()  # thrusters: B (3, 5), row-major (harness.truth.thrusters.allocation_matrix)
    WAV_PTR = auto()  # waves: samples (S, N, 2) of [y, w_p z], or 0
    WAV_S = auto()  # waves: S
    WAV_P = auto()  # waves: (NW,) the WaveNumber entries (wave_numbers())


class FloatSlot(_InOrder):
    """The float64 slots of a row."""

    PERIOD = auto()  # a Gauss-Markov disturbance's sampling period (s)
    CUR_X = auto()  # a constant current's earth-frame velocity (m/s; 0 in still water)
    CUR_Y = auto()
    CUR_PERIOD = auto()  # a Gauss-Markov current's sampling period (s)
    WAV_PERIOD = auto()  # the waves' sampling period (s)


class ContactField(_InOrder):
    """Where mjData keeps its contacts: byte offsets found at run time (``native._find_contact_layout``)."""

    NCON = auto()  # int32 ncon, in mjData
    CONTACT = auto()  # the pointer to the mjContact array, in mjData
    SIZE = auto()  # the size of one mjContact
    GEOM1 = auto()  # int32 geom1, in an mjContact
    GEOM2 = auto()  # int32 geom2
    DIST = auto()  # float64 dist


class Disturbance(_InOrder):
    """The disturbance models the callback knows, as ``IntSlot.DKIND`` holds them (harness.truth.disturbances)."""

    NONE = auto()
    CONSTANT = auto()
    SINUSOIDAL = auto()
    GAUSS_MARKOV = auto()


#: The disturbance classes of :mod:`harness.truth.disturbances`, by the kind the callback knows them as.
DISTURBANCE_KINDS = {"NoDisturbance": Disturbance.NONE, "ConstantDisturbance": Disturbance.CONSTANT,
                     "SinusoidalDisturbance": Disturbance.SINUSOIDAL, "GaussMarkovDisturbance": Disturbance.GAUSS_MARKOV}

TERMS = len(FEATURES)  # the regressor phi of harness.truth.hydrodynamics: W is (TERMS, 3), row-major, first in COEF


class Coefficient(IntEnum):
    """The entries of ``IntSlot.COEF`` after W (its first 3 TERMS entries): the mass matrix's and M_A's."""

    @staticmethod
    def _generate_next_value_(name, start, count, last_values):
        return 3 * TERMS + count

    M11 = auto()
    M22 = auto()
    M23 = auto()
    M33 = auto()
    A11 = auto()  # M_A, the added mass
    A22 = auto()
    A23 = auto()
    A32 = auto()


NCOEF = 3 * TERMS + len(Coefficient)


class WaveNumber(_InOrder):
    """The entries of ``IntSlot.WAV_P`` (harness.truth.waves.Waves)."""

    K_X = auto()  # first-order load gains, N/m, N/m, N m/m
    K_Y = auto()
    K_N = auto()
    DIRECTION = auto()  # beta, rad
    DRIFT_GAIN = auto()  # 1/2 rho g C, of the slowly varying drift
    LENGTH = auto()  # m
    BEAM = auto()  # m
    WAVENUMBER = auto()  # k_p, 1/m


def coefficients(W, m11: float, m22: float, m23: float, m33: float, added_mass) -> np.ndarray:
    """The ``IntSlot.COEF`` array: W (TERMS, 3) row-major, then the entries of :class:`Coefficient`."""
    out = np.empty(NCOEF, dtype=np.float64)
    out[:3 * TERMS] = np.asarray(W, dtype=np.float64).reshape(TERMS, 3).ravel()
    ma = np.asarray(added_mass, dtype=np.float64)
    for slot, value in ((Coefficient.M11, m11), (Coefficient.M22, m22), (Coefficient.M23, m23), (Coefficient.M33, m33),
                        (Coefficient.A11, ma[0, 0]), (Coefficient.A22, ma[1, 1]), (Coefficient.A23, ma[1, 2]),
                        (Coefficient.A32, ma[2, 1])):
        out[slot] = value
    return out


def wave_numbers(waves) -> np.ndarray:
    """The ``IntSlot.WAV_P`` array of a :class:`harness.truth.waves.Waves`, in the order of :class:`WaveNumber`."""
    values = {WaveNumber.K_X: waves.gain[0], WaveNumber.K_Y: waves.gain[1], WaveNumber.K_N: waves.gain[2],
              WaveNumber.DIRECTION: waves.direction, WaveNumber.DRIFT_GAIN: waves.drift_gain,
              WaveNumber.LENGTH: waves.length, WaveNumber.BEAM: waves.beam, WaveNumber.WAVENUMBER: waves.wavenumber}
    return np.array([values[w] for w in WaveNumber], dtype=np.float64)


NI, NF, NC, NW = len(IntSlot), len(FloatSlot), len(ContactField), len(WaveNumber)  # slots of each kind

#: A fingerprint of the declaration above: every name and value, the sizes and the contact log's capacity.
LAYOUT_ID = zlib.crc32(repr((MAX_SIMS, CONTACT_CAPACITY, TERMS,
                             [(e.__name__, [(m.name, int(m)) for m in e])
                              for e in (IntSlot, FloatSlot, ContactField, Disturbance, Coefficient, WaveNumber)],
                             sorted((k, int(v)) for k, v in DISTURBANCE_KINDS.items()))).encode())
