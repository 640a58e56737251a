"""The open-loop input of :mod:`controllers.open_loop`, compiled for the harness's native loop
(:class:`controllers.base.NativeStep`; numba, cached on disk)."""

from __future__ import annotations

from numba import njit


@njit(cache=True, nogil=True)
def step(i, t, eta, nu, tgt, edge_i, edge_j, edge_eta, edge_nu, edge_in_g, edge_in_h, args, tau):
    """tau(t) of :meth:`controllers.open_loop.OpenLoop.act` into every row of ``tau``: the last segment whose start is
    <= t + 1e-9 (``bisect_right`` of the starts, less one), zero before the first. ``args`` = (starts (S,), taus
    (S, 3)); the state is never read."""
    starts, taus = args
    x = t + 1e-9
    k = -1
    for s in range(starts.shape[0]):
        if starts[s] <= x:
            k = s
        else:
            break
    for r in range(tau.shape[0]):
        for c in range(tau.shape[1]):
            tau[r, c] = taus[k, c] if k >= 0 else 0.0
