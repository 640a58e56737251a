"""The timestep convergence study: a scenario at several physics timesteps against a fine reference.

``cybership-harness convergence SCENARIO`` runs the scenario (no recording) at the reference timestep (default
0.5 ms) and at each candidate (by default the control period divided by 1, 2, 4, 5 and 10), and reports,
for each candidate, the largest distance between a vessel's position and the reference's at every recorded sample
over the whole duration, the largest heading difference, and the largest difference of any verdict's margin. A
candidate is *converged* when the positions stay within the tolerance (default 1e-4 m), every verdict passes or
fails as in the reference, and every margin is within the tolerance. The coarsest converged candidate is the
timestep a scenario should use: the control period and the disturbance's sampling period stay what they are, only
the integration of the physics between control steps changes.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

REFERENCE = 0.0005  # s
TOLERANCE = 1e-4  # m, and the units of each margin


@dataclass(frozen=True)
class Row:
    timestep: float  # s
    position: float  # m: max over samples and vessels of ||q_i(t) - q_i,ref(t)||
    heading: float  # rad: max |psi_i(t) - psi_i,ref(t)|
    margin: float  # max over verdicts of |margin - margin_ref| (each in its own unit)
    same_verdicts: bool  # every verdict passes or fails as in the reference (and the same verdicts are judged)
    wall: float  # s
    fault: str | None

    def converged(self, tolerance: float) -> bool:
        return self.fault is None and self.same_verdicts and self.position <= tolerance and self.margin <= tolerance


def candidates(control_period: float, finest: float) -> list[float]:
    """The timesteps control_period / k, k in 1, 2, 4, 5, 10, that are coarser than ``finest``, coarsest first."""
    return [control_period / k for k in (1, 2, 4, 5, 10) if control_period / k > finest * (1 + 1e-9)]


def _margins(result) -> dict:
    return {name: (v.passed, v.margin) for name, v in result.verdicts.items()}


def _compare(ref, result, timestep: float, wall: float) -> Row:
    a, b = ref.trajectory, result.trajectory
    rows = min(len(a.t), len(b.t))
    if rows and not np.allclose(a.t[:rows], b.t[:rows], rtol=0, atol=1e-9):
        raise RuntimeError("the sample times differ: the record period must not depend on the timestep")
    dq = np.linalg.norm(a.eta[:rows, :, :2] - b.eta[:rows, :, :2], axis=2)
    dpsi = np.abs(a.eta[:rows, :, 2] - b.eta[:rows, :, 2])
    position = float(dq.max()) if dq.size else 0.0
    heading = float(dpsi.max()) if dpsi.size else 0.0
    if len(b.t) != len(a.t):
        position = heading = math.inf
    ma, mb = _margins(ref), _margins(result)
    same = ma.keys() == mb.keys() and all(ma[k][0] == mb[k][0] for k in ma)
    diffs = [abs(ma[k][1] - mb[k][1]) if math.isfinite(ma[k][1]) and math.isfinite(mb[k][1]) else
             (0.0 if ma[k][1] == mb[k][1] else math.inf) for k in ma if k in mb]
    fault = None if result.fault is None else result.fault.kind
    return Row(timestep, position, heading, max(diffs, default=0.0), same, wall, fault)


def study(scenario, timesteps=None, *, reference: float = REFERENCE, tolerance: float = TOLERANCE, progress=None):
    """Run ``scenario`` at ``reference`` and at each of ``timesteps`` (default :func:`candidates`); return
    (reference wall time s, reference fault kind or None, [Row])."""
    from harness.loop import runner

    say = progress or (lambda line: None)
    timesteps = candidates(scenario.physics.control_period, reference) if timesteps is None else list(timesteps)
    runs = [scenario.with_timestep(reference, "--reference")] + [scenario.with_timestep(h) for h in timesteps]  # bad input first
    start = time.perf_counter()
    ref = runner.execute(runs[0])
    ref_wall = time.perf_counter() - start
    say(f"reference {reference * 1000:g} ms: {ref_wall:.1f} s wall")
    rows = []
    for h, sc in zip(timesteps, runs[1:]):
        start = time.perf_counter()
        result = runner.execute(sc)
        row = _compare(ref, result, h, time.perf_counter() - start)
        rows.append(row)
        say(format_row(row, tolerance))
    return ref_wall, None if ref.fault is None else ref.fault.kind, rows


def format_row(row: Row, tolerance: float) -> str:
    ok = "converged" if row.converged(tolerance) else "NOT converged"
    extra = f"; fault {row.fault}" if row.fault else ""
    verdicts = "same verdicts" if row.same_verdicts else "verdicts DIFFER"
    return (f"timestep {row.timestep * 1000:g} ms: positions within {row.position:.2e} m, headings {row.heading:.2e} "
            f"rad, margins {row.margin:.2e}, {verdicts}, {row.wall:.1f} s wall: {ok}{extra}")


def table(rows, tolerance: float) -> str:
    """The study as a Markdown table (for the docs)."""
    out = ["| timestep, ms | max position difference, m | max heading difference, rad | max margin difference | "
           "verdicts | wall, s | converged |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r.timestep * 1000:g} | {r.position:.2e} | {r.heading:.2e} | {r.margin:.2e} | "
                   f"{'same' if r.same_verdicts else 'differ'} | {r.wall:.1f} | "
                   f"{'yes' if r.converged(tolerance) else 'no'} |")
    return "\n".join(out)
