"""Requirements in Signal Temporal Logic, monitored by RTAMT: anyone's claims about a run, beside the paper's four.

A requirement is a name, an STL formula in RTAMT's syntax over the signals of :mod:`harness.judge.signals` (time
bounds in seconds), and a description::

    [[requirements]]
    name = "keeps_apart"
    formula = "always (min_distance >= 1.4)"
    description = "no two hull centres closer than 1.4 m"

Its margin is the formula's robustness at t = 0, in the unit of its signals (RTAMT's discrete-time quantitative
semantics: ``x >= c`` is x - c; ``and``, ``or``, ``not`` are min, max and negation; ``always[a:b]`` and
``eventually[a:b]`` the min and max over the control steps in [t + a, t + b]; ``until`` as RTAMT defines it). It
passes when the margin is positive. It is judged on the control-step grid, from the run's base signals
(:class:`harness.judge.signals.Base`), which a run folder keeps: ``cybership-harness judge`` re-judges a finished run
from them, bit for bit.

RTAMT (``rtamt`` 0.4.10, discrete-time offline specification) does the monitoring. What this module adds is what
RTAMT does not check, measured: it would evaluate a formula that names an unknown signal (a ``KeyError`` after a
warning on the root logger), parse ``a b`` as two formulas and judge the last, take a bound that is not a multiple
of the period at evaluation only, and shrink a window that runs past the end of the trace without a word. So a
formula is checked before the run (:func:`compile_requirement`): its names resolved as signals of the scenario, its
text parsed as one formula, every bound a multiple of the control period with a <= b, and its horizon (the sum of
the upper bounds along nested future operators) within the run's duration. A run that stopped before a formula's
horizon leaves that requirement not judged; a signal that is not finite where it is read fails it (-inf).

The paper's claims ``no_collision`` (its distance part), ``connectivity`` and ``region_tracking`` are written here
as built-in requirements too (:func:`claim_requirements`); their robustness equals the native verdicts' margins
(:mod:`harness.judge.verdicts`, which also report the contacts, the worst point and when each vessel entered the
region), a test checks it on every bundled scenario.
"""

from __future__ import annotations

import functools
import logging
import math
import re
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from harness.judge.signals import SIGNALS, Base, Facts, derive, report_field, reported, resolve

#: Names a signal cannot have in RTAMT's grammar (its keywords and units): none of ours is one, and a test checks it.
RESERVED = frozenset("""s ms us ns ps G F U W H O S X Y sX sY always eventually until unless historically once since
next prev and or not implies iff xor rise fall abs sqrt exp pow true false TRUE FALSE input output const float int
real long complex bool topic import from specification assertion time""".split())


@dataclass(frozen=True)
class Requirement:
    """One ``[[requirements]]`` entry (or a built-in claim written in STL: ``builtin``)."""

    name: str
    formula: str
    description: str = ""
    builtin: bool = False
    guide: bool = False  # judged and shown, never claimed: it warns of a failure (a campaign's guides)


@dataclass
class Compiled:
    """A requirement checked against a scenario: its signals, its horizon (s) and whether it has an unbounded
    temporal operator (which reads to the end of the run, whatever its length); ``spec`` the parsed RTAMT spec."""

    requirement: Requirement
    signals: tuple[str, ...]
    horizon: float
    unbounded: bool
    period: float
    spec: object = field(repr=False, default=None)

    @property
    def unit(self) -> str:
        """The unit of its signals: theirs when they share one, else each named."""
        units = []
        for name in self.signals:
            u = _unit_of(name)
            u = "" if u == "1" else u  # a ratio: no unit to print
            if u not in units:
                units.append(u)
        return units[0] if len(units) == 1 else " | ".join(u or "1" for u in units) if units else ""

    @property
    def scale(self) -> float:
        """What its relative margin is a fraction of: the smallest non-zero |constant| it compares with (the
        threshold, as L is no_collision's), else 1."""
        constants = [abs(float(c)) for c in re.findall(r"(?<![\w.])\d+(?:\.\d*)?(?:[eE][-+]?\d+)?",
                                                          _without_bounds(self.requirement.formula))]
        constants = [c for c in constants if c > 0]
        return min(constants) if constants else 1.0


class RequirementError(ValueError):
    """A formula that cannot be judged for a scenario: one line, the reason."""


def identifiers(formula: str) -> list[str]:
    """The identifiers of a formula, by RTAMT's own lexer (its operators' keywords are not identifiers)."""
    from antlr4 import InputStream
    from rtamt.antlr.parser.stl.LtlLexer import LtlLexer

    lexer = LtlLexer(InputStream(formula))
    lexer.removeErrorListeners()
    return [t.text for t in lexer.getAllTokens() if t.type == LtlLexer.Identifier]


def compile_requirement(requirement: Requirement, facts: Facts, period: float, duration: float) -> Compiled:
    """The requirement checked for a scenario (``facts``, control ``period`` s, ``duration`` s): raises
    :class:`RequirementError` with one line when it cannot be judged there."""
    formula = requirement.formula
    if not formula.strip():
        raise RequirementError("an empty formula")
    names = []
    for name in identifiers(formula):
        why = resolve(name, facts)
        if why is not None:
            raise RequirementError(why)
        if name not in names:
            names.append(name)
    spec = _spec(formula, names, period)
    horizon, unbounded = _horizon(spec.ast.specs[0], Fraction(_period_ns(period), 10**9))
    if float(horizon) > duration + 1e-9:
        raise RequirementError(f"its time bounds look {float(horizon):g} s ahead of t = 0, past the run's duration "
                               f"of {duration:g} s")
    return Compiled(requirement, tuple(names), float(horizon), unbounded, period, spec)


def _spec(formula: str, names: list[str], period: float):
    """The parsed RTAMT spec: one formula (wrapped in parentheses, so that ``a b`` is an error, not two formulas of
    which RTAMT would judge the last), bounds multiples of the period, a <= b."""
    import rtamt

    spec = rtamt.StlDiscreteTimeOfflineSpecification()
    for name in names:
        spec.declare_var(name, "float")
    spec.spec = f"({formula})"
    spec.set_sampling_period(_period_ns(period), "ns", 0.1)  # integer ns: RTAMT scales a float period inexactly
    try:
        spec.parse()
    except rtamt.RTAMTException as exc:
        if _several(formula, names, period):
            raise RequirementError("more than one formula side by side: join them with and, or, implies") from None
        raise RequirementError(_reason(str(exc), formula)) from None
    except Exception as exc:  # noqa: BLE001 - RTAMT's parser raises others on some inputs (a number it cannot read)
        raise RequirementError(f"RTAMT cannot parse it ({type(exc).__name__}: {exc})") from None
    step = Fraction(_period_ns(period), 10**9)
    for node in _timed(spec.ast.specs[0]):
        a, b = _bound(node, "begin"), _bound(node, "end")
        for x in (a, b):
            if (x / step).denominator != 1:
                raise RequirementError(f"the time bound {float(x):g} s is not a multiple of the control period "
                                       f"{float(step):g} s (the grid it is judged on)")
        if a > b:
            raise RequirementError(f"the time interval [{float(a):g}:{float(b):g}] ends before it begins")
    return spec


def _several(formula: str, names: list[str], period: float) -> bool:
    """Whether RTAMT reads the formula, unwrapped, as several formulas (``always (p) eventually (q)``)."""
    import rtamt

    spec = rtamt.StlDiscreteTimeOfflineSpecification()
    for name in names:
        spec.declare_var(name, "float")
    spec.spec = formula
    spec.set_sampling_period(_period_ns(period), "ns", 0.1)
    try:
        spec.parse()
    except Exception:  # noqa: BLE001 - not several formulas, but wrong: the wrapped text's error says how
        return False
    return len(spec.ast.specs) > 1


def _reason(message: str, formula: str) -> str:
    """RTAMT's message in one line: ``syntax error at column 12: mismatched input '<EOF>'`` (the column of the
    formula as written, from 1; the parentheses this module puts around it are not counted)."""
    message = message.replace("RTAMT Exception:", "").strip()
    m = re.match(r"^1:(\d+):\s*(.*)$", message)
    if m:
        text = m[2].split(" expecting")[0].replace("Syntax ERROR, ", "")
        column = int(m[1])  # 0-based in the wrapped text: 1-based in the formula
        if column > len(formula):  # at the parenthesis this module closes it with
            return "RTAMT: syntax error: the formula ends before it is complete"
        return f"RTAMT: syntax error at column {column}: {text}"
    return f"RTAMT: {message}"


def _period_ns(period: float) -> int:
    return int(round(period * 1e9))


_NS = {"s": 10**9, "ms": 10**6, "us": 10**3, "ns": 1, "": 10**9}


def _bound(node, which: str) -> Fraction:
    """A timed operator's bound in s (RTAMT keeps the number and its unit; no unit means the other bound's, else s)."""
    value = node.begin if which == "begin" else node.end
    unit = (node.begin_unit if which == "begin" else node.end_unit) or node.end_unit or node.begin_unit or "s"
    return Fraction(value) * _NS[unit] / 10**9


def _timed(node):
    from rtamt.syntax.node.stl.timed_always import TimedAlways
    from rtamt.syntax.node.stl.timed_eventually import TimedEventually
    from rtamt.syntax.node.stl.timed_historically import TimedHistorically
    from rtamt.syntax.node.stl.timed_once import TimedOnce
    from rtamt.syntax.node.stl.timed_since import TimedSince
    from rtamt.syntax.node.stl.timed_until import TimedUntil

    if isinstance(node, (TimedAlways, TimedEventually, TimedUntil, TimedOnce, TimedHistorically, TimedSince)):
        yield node
    for child in node.children:
        yield from _timed(child)


def _horizon(node, step: Fraction) -> tuple[Fraction, bool]:
    """How far ahead of t a formula reads (s): the upper bounds added along nested future operators (``next``: one
    step); and whether an unbounded future operator reads to the end of the trace."""
    from rtamt.syntax.node.ltl.always import Always
    from rtamt.syntax.node.ltl.eventually import Eventually
    from rtamt.syntax.node.ltl.next import Next
    from rtamt.syntax.node.ltl.strong_next import StrongNext
    from rtamt.syntax.node.ltl.until import Until
    from rtamt.syntax.node.stl.timed_always import TimedAlways
    from rtamt.syntax.node.stl.timed_eventually import TimedEventually
    from rtamt.syntax.node.stl.timed_until import TimedUntil

    parts = [_horizon(child, step) for child in node.children]
    horizon = max((p[0] for p in parts), default=Fraction(0))
    unbounded = any(p[1] for p in parts)
    if isinstance(node, (TimedAlways, TimedEventually, TimedUntil)):
        horizon += _bound(node, "end")
    elif isinstance(node, (Next, StrongNext)):
        horizon += step
    elif isinstance(node, (Always, Eventually, Until)):
        unbounded = True
    return horizon, unbounded


def _without_bounds(formula: str) -> str:
    return re.sub(r"\[[^\]]*\]", " ", formula)


def _unit_of(name: str) -> str:
    from harness.judge.signals import _parse

    signal, _ = _parse(name)
    return signal.unit if signal is not None else "?"


# --- judging ------------------------------------------------------------------------------------------------------

def robustness(compiled: Compiled, signals: dict[str, np.ndarray], steps: int) -> np.ndarray:
    """RTAMT's robustness at every one of ``steps`` control steps (S,), from the named signals (S,) each."""
    data = {"time": [k * compiled.period for k in range(steps)]}
    data.update({name: np.asarray(signals[name], dtype=float).tolist() for name in compiled.signals})
    logging.getLogger().disabled, was = True, logging.getLogger().disabled
    try:
        result = compiled.spec.evaluate(data)
    finally:
        logging.getLogger().disabled = was
    return np.array([float(r) for _, r in result])


def judge(compiled: Compiled, base: Base, planned_duration: float, series: dict | None = None):
    """(verdict, None) or (None, why it is not judged) for one requirement on a run's base signals; ``series`` (a
    dict) gets its robustness over time, ``{name: (t, rho)}``."""
    from harness.judge.verdicts import Verdict

    req = compiled.requirement
    steps = len(base.t)
    if steps < 2:
        return None, "the run has fewer than two control steps: nothing to judge a formula on"
    ended = float(base.t[-1])
    if ended < compiled.horizon - 1e-9:
        return None, (f"the run ends at t = {ended:g} s, before the formula's horizon of {compiled.horizon:g} s"
                      + ("" if ended >= planned_duration - 1e-9 else f" (it was to end at {planned_duration:g} s)"))
    signals = derive(base, compiled.signals)
    for name in compiled.signals:
        if reported(name) and report_field(name) not in (base.reported or {}):
            return None, (f"{name} is what the controller reports about itself, and this run kept none (no "
                          "requirement read a reported signal when it ran, so none was logged)")
        if reported(name) and np.isnan(signals[name]).any():
            first = float(base.t[np.flatnonzero(np.isnan(signals[name]))[0]])
            return None, (f"{name} is what the controller reports about itself, and it reported none at t = "
                          f"{first:g} s (Diagnostics.{report_field(name)})")
    detail = {"formula": req.formula, "description": req.description, "signals": list(compiled.signals),
              "horizon_s": compiled.horizon, "steps": steps, "builtin": req.builtin}
    bad = [name for name, s in signals.items() if not np.all(np.isfinite(s))]
    if bad:
        first = min(float(base.t[np.flatnonzero(~np.isfinite(signals[name]))[0]]) for name in bad)
        return Verdict(req.name, False, -math.inf, compiled.unit, {**detail, "not_finite": bad},
                       f"{', '.join(bad)} not finite from t = {first:g} s: the run diverged", compiled.scale), None
    rob = robustness(compiled, signals, steps)
    if series is not None:
        series[req.name] = (np.asarray(base.t, dtype=float), rob)
    margin = float(rob[0])
    summary = (f"{req.formula}: robustness {margin:+.4g} {compiled.unit} at t = 0"
               + (f" ({req.description})" if req.description else ""))
    return Verdict(req.name, margin > 0, margin, compiled.unit, detail, summary, compiled.scale), None


def judge_requirements(scenario, base: Base, requirements=None, series: dict | None = None) -> tuple[dict, dict]:
    """The verdicts of a scenario's ``[[requirements]]`` (or of ``requirements``) on a run's base signals, and
    why each one left out was not judged: ``({name: Verdict}, {name: why})``. ``series``, a dict, gets each judged
    requirement's robustness over time, ``{name: (t, rho)}``."""
    requirements = scenario.requirements if requirements is None else requirements
    verdicts, not_judged = {}, {}
    for req in requirements:
        compiled = compile_requirement(req, base.facts, scenario.physics.control_period, scenario.duration)
        verdict, why = judge(compiled, base, scenario.duration, series)
        if verdict is not None:
            verdicts[req.name] = verdict
        else:
            not_judged[req.name] = why
    return verdicts, not_judged


def is_guide(requirement: Requirement) -> bool:
    """Whether a requirement is judged and shown but never claimed: marked ``guide = true`` (a campaign's guides
    are), or reading what the controller reports about itself (:func:`reads_report`)."""
    return requirement.guide or bool(reads_report(requirement))


def reads_report(requirement: Requirement) -> tuple[str, ...]:
    """The reported signals a requirement reads (:func:`harness.judge.signals.reported`): the controller's word, so
    the requirement is never claimed, and can only guide a search."""
    return _reported_in(requirement.formula)


@functools.lru_cache(maxsize=1024)
def _reported_in(formula: str) -> tuple[str, ...]:
    return tuple(dict.fromkeys(n for n in identifiers(formula) if reported(n)))


def claim_requirements(scenario, links: int) -> list[Requirement]:
    """The paper's claims written in STL, for a scenario with ``links`` initial links: the distance part of
    no_collision, connectivity and region_tracking (what the native verdicts' margins are)."""
    fleet, out = scenario.fleet, []
    if fleet.n > 1:
        out.append(Requirement("no_collision", f"always (min_distance >= {fleet.collision_distance!r})",
                               "the centres of every pair farther apart than L (eq. (9)), at every control step",
                               builtin=True))
    if fleet.communication_radius is not None and links:
        out.append(Requirement("connectivity", f"always (max_link_length <= {fleet.communication_radius!r})",
                               "every initial link shorter than R (eq. (5)), at every control step", builtin=True))
    v = scenario.verdicts
    if scenario.target is not None and scenario.duration - v["settle_time"] >= v["region_window"] - 1e-9:
        # judged, as the native verdict is, over a settled window of at least region_window
        bound = float(scenario.target.params["radius"]) + v["region_tolerance"]
        settle, end = v["settle_time"], scenario.duration
        out.append(Requirement("region_tracking", f"always[{settle!r}:{end!r}] (max_target_distance <= {bound!r})",
                               "every vessel within r0 + region_tolerance of q0 from settle_time on", builtin=True))
    return out


def signal_table() -> list[tuple[str, str, str, str]]:
    """(name, unit, family, meaning) of every signal, for ``cybership-harness signals`` and the docs."""
    return [(s.name, s.unit, s.family, s.meaning + (f" (needs {s.needs.replace('_', ' ')})" if s.needs else ""))
            for s in SIGNALS]
