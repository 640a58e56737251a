"""Which claims a run makes, and its status: passed, failed or inconclusive. No claim passes unjudged.

A scenario's claims are the verdicts that apply to it (:func:`applicable`), unless its ``[verdicts] claims`` narrows
them on purpose; then only those are claimed, and the others are reported as *not claimed*, not as unjudged:

* ``no_collision``: a fleet of two or more vessels;
* ``connectivity``: a communication radius and at least one initial link (eq. (5));
* ``region_tracking``: a ``[target]``, and a controller that closes the loop (Theorem 1 is about the closed loop);
* ``bounded``: a controller that closes the loop;
* ``information_structure``: when the run checks it (``--check-information-structure``), in a fleet of two or
  more.

A run's status (:func:`status`):

* **failed** when a claimed verdict failed, or a fault stopped the run (divergence, the controller's exception, a
  malformed tau, Ctrl-C): whatever else was judged, the run did not show the claims;
* **inconclusive** when nothing failed but a claim could not be judged (the run too short for the settled window,
  stopped before its first step), or the run makes no claim at all: exit code 3, never a pass;
* **passed** when every claim was judged and held.

Nothing here imports the code under test: whether the controller closes the loop is what its factory declared,
read from the scenario (:class:`harness.scenarios.scenario.ControllerSpec`).
"""

from __future__ import annotations

#: Every claim a run can make, in the order the verdict table shows them.
CLAIMS = ("no_collision", "connectivity", "region_tracking", "bounded", "information_structure")
#: A run's status, and the exit code of each (``cybership-harness run``).
STATUSES = {"passed": 0, "failed": 1, "inconclusive": 3}


def needs(n_vessels: int, has_links: bool, has_target: bool, closes_loop: bool) -> dict[str, tuple[bool, str]]:
    """For every claim of :data:`CLAIMS` but the information structure, whether a scenario of this kind can make it,
    and what it needs: the one statement of the rules above (the scenario's ``[verdicts] claims`` is checked against
    it too)."""
    return {"no_collision": (n_vessels > 1, "two vessels or more"),
            "connectivity": (has_links, "fleet.communication_radius (the links of eq. (5))"),
            "region_tracking": (has_target and closes_loop, "a [target] and a controller that closes the loop"),
            "bounded": (closes_loop, "a controller that closes the loop")}


def applicable(scenario, n_links: int, checked_information_structure: bool = False,
               closes_loop: bool | None = None) -> tuple[str, ...]:
    """The claims that apply to ``scenario`` (a :class:`harness.scenarios.scenario.Scenario`) whose initial graph has
    ``n_links`` links, in :data:`CLAIMS` order. ``closes_loop`` is whether the controller closes the loop: by default
    what the scenario's controller declared (a controller handed to the run as an object, whose declaration is
    unknown, is held to every claim)."""
    if closes_loop is None:
        closes_loop = bool(getattr(scenario.controller, "closed_loop", True))
    n = scenario.fleet.n
    made = needs(n, scenario.fleet.communication_radius is not None and n_links > 0, scenario.target is not None,
                 closes_loop)
    out = [c for c in CLAIMS if c in made and made[c][0]]
    if checked_information_structure and n > 1:  # one vessel has nothing it must not know
        out.append("information_structure")
    return tuple(out)


def claimed(scenario, n_links: int, checked_information_structure: bool = False,
            closes_loop: bool | None = None) -> tuple[str, ...]:
    """The claims the run makes: ``[verdicts] claims`` when the scenario narrows them (with the information-structure
    check when it is asked for), else every applicable one (:func:`applicable`); and every requirement the
    scenario writes (``[[requirements]]``, :mod:`harness.judge.requirements`), after them, but its guides
    (:func:`harness.judge.requirements.is_guide`: marked ``guide = true``, as a campaign's guides are, or reading a
    reported signal, since the controller's word is no claim's evidence)."""
    from harness.judge.requirements import is_guide

    narrowed = getattr(scenario, "claims", None)
    # a requirement written is claimed, unless it is a guide (marked so, or reading the controller's own report)
    written = tuple(r.name for r in getattr(scenario, "requirements", ()) if not is_guide(r))
    if narrowed is None:
        return applicable(scenario, n_links, checked_information_structure, closes_loop) + written
    extra = ("information_structure",) if checked_information_structure and scenario.fleet.n > 1 else ()
    return tuple(c for c in CLAIMS if c in narrowed or c in extra) + written


def split(verdicts: dict, not_judged: dict, claims: tuple[str, ...], scenario=None) -> tuple[dict, dict, dict]:
    """The claimed verdicts, the claimed ones not judged (with why), and those measured or considered but not
    claimed (with why: ``[verdicts] claims`` leaves them out, or they do not apply). A claim neither judged nor
    explained is not judged, said so: it never passes by being absent."""
    kept = {k: v for k, v in verdicts.items() if k in claims}
    unjudged = {k: why for k, why in not_judged.items() if k in claims and k not in kept}
    for c in claims:
        if c not in kept and c not in unjudged:
            unjudged[c] = "no measurement of this claim was made in the run"
    narrowed = getattr(scenario, "claims", None) is not None
    others = {k: ("left out by verdicts.claims" if narrowed else "does not apply: Theorem 1 claims it of a controller "
                  "that closes the loop") for k in CLAIMS if (k in verdicts or k in not_judged) and k not in claims}
    marked = {r.name: r for r in getattr(scenario, "requirements", ())}
    for k in (*verdicts, *not_judged):
        if k in CLAIMS or k in claims or k in others:
            continue
        why = guide_why(marked[k]) if k in marked else GUIDE_WHY
        others[k] = why if k in verdicts else f"{why}; not judged: {not_judged[k]}"
    return kept, unjudged, others


def guide_why(requirement) -> str:
    """Why a guide is not claimed: :data:`REPORTED_WHY` when it reads a reported signal, else :data:`GUIDE_WHY`."""
    from harness.judge.requirements import reads_report

    return REPORTED_WHY if reads_report(requirement) else GUIDE_WHY


#: Why a guide is not claimed (it starts every such ``not_claimed`` entry): marked guide = true.
GUIDE_WHY = "a guide (guide = true): it warns of a failure, judged and shown, never claimed"
#: Why a requirement that reads a reported signal is not claimed.
REPORTED_WHY = ("reads what the controller reports about itself (a reported signal): a guide for a search, never a "
                "claim, since the verdicts rest on what the harness measures")


#: The fault of a run stopped by Ctrl-C: not the controller's doing, and no answer (inconclusive) unless a claim had
#: already failed.
INTERRUPTED = "interrupted"


def status(verdicts: dict, not_judged: dict, fault) -> str:
    """passed, failed or inconclusive (see the module docstring): ``verdicts`` the claimed verdicts (each with
    ``passed``), ``not_judged`` the claimed ones that could not be judged, ``fault`` the fault that stopped the run
    or None."""
    if any(not v.passed for v in verdicts.values()):
        return "failed"
    if fault is not None and getattr(fault, "kind", None) != INTERRUPTED:
        return "failed"
    # Ctrl-C stopped the run before it showed the claims (and none had failed): no answer, never a pass; nor is a
    # run that makes no claim at all ([verdicts] claims = [] and no requirement, or only guides)
    return "inconclusive" if not_judged or fault is not None or not verdicts else "passed"
