"""The controller's own diagnostics (:class:`controllers.base.Diagnostics`), read after every ``act`` and checked.

The harness records them, labelled as the controller's own, and judges nothing by them (the verdicts rest on what the
harness measures). A controller that offers none, or offers them wrong, loses nothing but their record.
"""

from __future__ import annotations

import numpy as np

#: The fields of :class:`controllers.base.Diagnostics` the harness takes, with their shapes (N: vessels).
PER_VESSEL = {"alpha": (3,), "w_norm": (), "P_i0": ()}
PAIRED = {"pairs": "P_ij", "links": "Q_ij"}


def diagnostics_of(controller, n: int) -> dict:
    """What a controller offers as ``controller.diagnostics`` (:class:`controllers.base.Diagnostics`), checked: each
    field of the right shape, as float arrays (pairs as valid 0-based integer index pairs); anything else, and any
    exception on the way, is dropped, so that a controller's diagnostics can never break the run or its recording."""
    try:
        return _diagnostics(getattr(controller, "diagnostics", None), n)
    except Exception:  # noqa: BLE001 - a diagnostics property that raises, an array that will not convert
        return {}


def checked(diagnostics, n: int) -> dict:
    """A :class:`controllers.base.Diagnostics` (or None) checked as :func:`diagnostics_of` checks a controller's."""
    try:
        return _diagnostics(diagnostics, n)
    except Exception:  # noqa: BLE001 - as diagnostics_of
        return {}


def _diagnostics(d, n: int) -> dict:
    out = {}
    if d is None:
        return out
    for name, tail in PER_VESSEL.items():
        value = _floats(getattr(d, name, None))
        if value is not None and value.shape == (n, *tail):
            out[name] = value
    v1 = _floats(getattr(d, "V1", None))
    if v1 is not None and v1.shape == ():
        out["V1"] = float(v1)
    for index, values in PAIRED.items():
        pairs, vals = getattr(d, index, None), _floats(getattr(d, values, None))
        raw = np.asarray(pairs) if pairs is not None else None
        if raw is None or raw.dtype.kind not in "iu" or raw.size % 2:
            continue  # pairs of vessel indices are integers
        pairs = raw.astype(int).reshape(-1, 2)
        if vals is not None and vals.shape == (len(pairs),) and np.all((pairs >= 0) & (pairs < n)):
            out[index], out[values] = pairs, vals
    return out


def _floats(value):
    if value is None:
        return None
    array = np.asarray(value)
    if array.dtype.kind not in "biuf":  # complex, object, text: not a real number
        return None
    return array.astype(float)
