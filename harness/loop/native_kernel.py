"""The native closed loop's compiled part: control periods of a fleet as one numba call
(:mod:`harness.loop.native` drives it; a template, compiled per controller kernel by
:func:`harness.loop.native.periods_for` and cached on disk; ``nogil``).

Each control period does, in this order, what the Python loop (:class:`harness.loop.env.FleetEnv` with the runner's
observers) does, with the same compiled functions where the Python loop has them:

1. **decide** step k: each vessel's compiled controller on vessel i's own observation (its own rows, and the edge
   rows with ``edge_i == i`` in their order, as :meth:`controllers.base.Observations.vessels` unpacks them), tau
   checked finite and saturated by ``fleet.thrust_limits``, the requirement signals' row k (:class:`SignalLog`'s
   arrays) and the judge's step (:func:`harness.judge.measures.judge_step`). On thrusters tau is a request: the
   actuators' actual state and forces at t_k, the allocation to commands, and the delivered tau B f (what is
   judged), as :meth:`harness.loop.env.FleetEnv.step` has them;
2. **physics**: tau into the motors (or the callback's buffer; on thrusters, the commands), ``mj_step``
   ``substeps`` times through MuJoCo's C API (a ctypes function pointer: the callbacks installed are the native
   ones, which need no GIL);
3. **after the physics**: MuJoCo's warnings; before the final step, the final state's ``mj_forward``;
4. **observe**: the state (:func:`harness.truth.state.fleet_state`) and the edges
   (:func:`harness.loop.observe.observe_edges`; for a fleet of :data:`harness.truth.geometry.DIRECT_BELOW` vessels or
   more, the pairs within the danger radius from the cell list, :func:`harness.truth.cells.pairs_within`, as
   :class:`harness.loop.neighbours.InformationStructure` has them).

It returns to Python whenever Python has something to do: a recorded step (after its decide: the recorder, the
progress line), the final step, contacts logged by the callback (the judge's contact events are counted in Python),
a fault (tau or state not finite, a warning), the end of the block asked for, or more pairs within the danger radius
than the buffers hold (Python grows them, and the call resumes where it stopped).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from harness.judge.measures import judge_step
from harness.loop.observe import observe_edges
from harness.truth.allocation import allocate
from harness.truth.cells import pairs_within
from harness.truth.state import fleet_state
from harness.truth.thrusters_compiled import delivered, forces, surge_relative

# The controller's compiled step (controllers.base.NativeStep.kernel), a global of the module, so that numba caches
# the loop on disk (a kernel passed as an argument, or closed over, is typed anew in every process, and the cache
# misses). This file is a template: harness.loop.native.periods_for writes a copy of it for each kernel, with this
# line importing that kernel, and compiles the copy; the harness itself imports no controller's code.
kernel = None  # KERNEL

# phases: where a control period stands when the call returns, and where the next call resumes
DECIDE, PHYSICS, AFTER_PHYSICS, FORWARD, OBSERVE = range(5)
# why the call returned
RECORD, FINAL, TAU_NOT_FINITE, CONTACTS, WARNED, STATE_NOT_FINITE, BLOCK, PRE_FORWARD, CHECK, STOPPED, ROOM = range(11)
# the slots of the int64 counters array
C_SATURATED, C_EDGES, C_BAD, C_LOGGED, C_ALLOC_SATURATED, C_UNCONVERGED, C_ALLOCATED, C_STEP, C_PAIRS = range(9)


@njit(cache=True, nogil=True)
def periods(k, phase, stop_at, n_control, substeps, recorded, step_fn, forward_fn, m_ptr, d_ptr, qpos, qvel, ctrl,
            qidx, dof, warnings, contact_count, targets, has_target, g_edges, danger_radius, ei, ej, e_eta, e_nu,
            in_g, in_h, order, v_ej, v_eta, v_nu, v_g, v_h, rows0, eta, nu, tau, limits, has_limits, counters, bad,
            args, sig_t, sig_eta, sig_nu, sig_tau, sig_q0, j_state, j_direct, j_r0, j_R, j_L, j_settle,
            j_wlen, first_entry, max_dist, envelopes, worst_time, envelope_time, window_steps, h, thr, wls, thr_args,
            fleet, check_at, checked, raw_tau, stop_flag, own_eta, own_nu, h_pairs):
    """Run control periods from step ``k`` at ``phase`` until Python has something to do (see the module
    docstring). Returns (k, phase, why). ``recorded`` (n_control + 1,) marks the recorded steps; ``stop_at`` is
    the step whose decide ends the block (``BLOCK``) when nothing else returned first. With ``fleet`` the kernel is a
    fleet controller's, called once with i = -1 on the whole fleet's arrays. ``check_at`` (n_control + 1,) marks the
    steps at which Python checks a declared open loop before the decide (``CHECK``); ``checked`` is the step it has
    just checked, and ``raw_tau`` gets the tau the controller returned at such a step. ``stop_flag[0]`` set (by
    the time limit's watch, from another thread) stops the loop before the next step's decide (``STOPPED``).
    ``own_eta`` and ``own_nu`` (1, 3) are scratch: each vessel's own rows, copied for its kernel. ``h_pairs`` (M, 2)
    takes a large fleet's pairs within the danger radius (``j_direct`` false); when there are more than it, or
    than the edge buffers, hold, the call returns ``ROOM`` with their number in ``counters[C_PAIRS]``. With ``thr`` (a fleet on
    thrusters) the tau asked is the request, allocated (:func:`harness.truth.allocation.allocate`) to the commands
    that go into ``ctrl`` (N, 5), and the tau judged and logged is the one the actuators deliver at t_k, B f of their
    actual state (:func:`harness.truth.thrusters_compiled.delivered`), as :meth:`FleetEnv.step` has it."""
    n = eta.shape[0]
    q0 = np.empty(2)
    while True:
        if phase == DECIDE:
            if stop_flag[0] != 0:  # the time limit (the runner's watch raises it): stop before this step
                return k, DECIDE, STOPPED
            counters[C_STEP] = k  # the step being decided (where a kernel that raises stopped the run)
            if check_at[k] and checked != k:  # Python checks the declared open loop here first (harness.loop.native)
                return k, DECIDE, CHECK
            t = k * h
            tgt = targets[k]
            u = counters[C_EDGES]
            m = 2 * u
            if fleet:  # a fleet controller's compiled step: one call, every row
                kernel(-1, t, eta, nu, tgt, ei[:m], ej[:m], e_eta[:m], e_nu[:m], in_g[:m], in_h[:m], args, tau)
            else:
                # each vessel's own edge rows, in their order (a stable bucket by edge_i)
                count = np.zeros(n + 1, dtype=np.int64)
                for e in range(m):
                    count[ei[e] + 1] += 1
                for i in range(n):
                    count[i + 1] += count[i]
                fill = count[:n].copy()
                for e in range(m):
                    order[fill[ei[e]]] = e
                    fill[ei[e]] += 1
                for i in range(n):
                    a, b = count[i], count[i + 1]
                    kk = b - a
                    for r in range(kk):
                        e = order[a + r]
                        v_ej[r] = ej[e]
                        v_g[r], v_h[r] = in_g[e], in_h[e]
                        for c in range(3):
                            v_eta[r, c] = e_eta[e, c]
                            v_nu[r, c] = e_nu[e, c]
                    for c in range(3):  # its own rows, copied: the kernel is handed no view of the others'
                        own_eta[0, c], own_nu[0, c] = eta[i, c], nu[i, c]
                    kernel(i, t, own_eta, own_nu, tgt, rows0[:kk], v_ej[:kk], v_eta[:kk], v_nu[:kk], v_g[:kk],
                           v_h[:kk], args, tau[i:i + 1])
            if check_at[k]:  # the tau of a step the open-loop check compares, as the controller returned it
                for i in range(n):
                    for c in range(3):
                        raw_tau[i, c] = tau[i, c]
            for i in range(n):
                for c in range(3):
                    if not math.isfinite(tau[i, c]):
                        return k, DECIDE, TAU_NOT_FINITE
            if has_limits:
                for i in range(n):
                    clipped = False
                    for c in range(3):
                        x = min(max(tau[i, c], -limits[c]), limits[c])
                        if x != tau[i, c]:
                            clipped = True
                        tau[i, c] = x
                    if clipped:
                        counters[C_SATURATED] += 1
            if thr:
                (act, p, peaks, B, H, Hinv, pinv, vc, actual, u_r, thrust, requested, command, f, error, saturated,
                 lb, ub, u_rud, u_r_alloc, alloc_error) = thr_args
                for i in range(n):
                    for c in range(5):
                        actual[i, c] = act[i, c]
                    u_r[i] = surge_relative(eta[i, 2], nu[i, 0], vc[0], vc[1])
                    for c in range(3):
                        requested[i, c] = tau[i, c]
                forces(actual, u_r, p, thrust)
                failed = allocate(p, peaks, B, H, Hinv, pinv, wls, requested, actual, eta, nu, vc, u_r_alloc,
                                  command, f, error, saturated, lb, ub, u_rud)
                for i in range(n):
                    alloc_error[k, i] = error[i]
                    if saturated[i]:
                        counters[C_ALLOC_SATURATED] += 1
                counters[C_UNCONVERGED] += failed
                counters[C_ALLOCATED] += n
                delivered(thrust, B, tau)
            sig_t[k] = t
            for i in range(n):
                for c in range(3):
                    sig_eta[k, i, c], sig_nu[k, i, c], sig_tau[k, i, c] = eta[i, c], nu[i, c], tau[i, c]
            if has_target:
                q0[0], q0[1] = tgt[0], tgt[1]
                sig_q0[k, 0], sig_q0[k, 1] = tgt[0], tgt[1]
            counters[C_LOGGED] = k + 1  # the signal rows written
            judge_step(j_state, t, eta, nu, tau, q0, has_target, g_edges, j_direct, j_r0, j_R, j_L, j_settle,
                       j_wlen, first_entry, max_dist, envelopes, worst_time, envelope_time, window_steps)
            phase = PHYSICS
            if k == n_control:
                return k, PHYSICS, FINAL
            if recorded[k]:
                return k, PHYSICS, RECORD
            if k == stop_at:
                return k, PHYSICS, BLOCK
        if phase == PHYSICS:
            if thr:
                command = thr_args[12]
                for i in range(n):
                    for c in range(5):
                        ctrl[i, c] = command[i, c]
            else:
                for i in range(n):
                    for c in range(3):
                        ctrl[i, c] = tau[i, c]
            for _ in range(substeps):
                step_fn(m_ptr, d_ptr)
            phase = AFTER_PHYSICS
            if contact_count[0] > 0:
                return k, AFTER_PHYSICS, CONTACTS
        if phase == AFTER_PHYSICS:
            for w in range(warnings.shape[0]):
                if warnings[w] != 0:
                    return k, AFTER_PHYSICS, WARNED
            k += 1
            phase = OBSERVE
            if k == n_control:  # (Python reads the last stage's contact points first, as the Python loop has them)
                return k, FORWARD, PRE_FORWARD
        if phase == FORWARD:  # the final state, evaluated once, so that its contacts are judged too
            forward_fn(m_ptr, d_ptr)
            phase = OBSERVE
            if contact_count[0] > 0:
                return k, OBSERVE, CONTACTS
        if phase == OBSERVE:
            nbad = fleet_state(qpos, qvel, qidx, dof, eta, nu, bad)
            if nbad:
                counters[C_BAD] = nbad
                return k, OBSERVE, STATE_NOT_FINITE
            if j_direct:  # a small fleet: every pair checked (as InformationStructure.observe decides, by N)
                counters[C_EDGES] = observe_edges(eta, nu, g_edges, g_edges[:0], n, danger_radius, True, ei, ej,
                                                  e_eta, e_nu, in_g, in_h)
            else:
                pairs = pairs_within(eta, n, danger_radius, h_pairs) if danger_radius >= 0 else 0
                if pairs > h_pairs.shape[0] or 2 * (g_edges.shape[0] + pairs) > ei.shape[0]:
                    counters[C_PAIRS] = pairs
                    return k, OBSERVE, ROOM
                counters[C_EDGES] = observe_edges(eta, nu, g_edges, h_pairs[:pairs], n, danger_radius, False, ei,
                                                  ej, e_eta, e_nu, in_g, in_h)
            phase = DECIDE
