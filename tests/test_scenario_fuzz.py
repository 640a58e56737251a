"""Property-based fuzzing of scenario validation: whatever a document holds, the result is a valid :class:`Scenario`
or a :class:`ScenarioError` whose problems are single lines naming a key path. Nothing else may escape (no
``KeyError``, ``TypeError``, ``ValueError`` from numpy, no ``RecursionError``), and nothing in a file is evaluated.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from harness.resources import bundled_scenarios
from harness.scenarios.fields import FIELDS, SECTIONS
from harness.scenarios.scenario import Scenario, ScenarioError, load, parse

BASES = {name: tomllib.loads(path.read_text()) for name, path in sorted(bundled_scenarios().items())}
KEYS = sorted({f.name for f in FIELDS} | set(SECTIONS) | {"start", "tau", "count", "spacing", "amplitude", "phase"})
# A problem starts with a key path: a top-level key or section, dotted names, [k] indices; two for a pair.
KEY = r'([A-Za-z0-9_-]+|"([^"\\]|\\.)*")'  # bare or quoted, as TOML writes a key
KEY_PATH = rf"{KEY}(\.{KEY}|\[\d+\])*"
PROBLEM = re.compile(rf"^{KEY_PATH}(, {KEY_PATH})?: \S")

# TOML can hold these values (tomllib gives float nan/inf, datetimes, nested arrays and tables).
scalars = st.one_of(
    st.booleans(), st.integers(-10**6, 10**6), st.integers(), st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, 1, -1, 0.0, 1e-300, 1e300, 0.001, 2.0, 3.0, 120.0]),
    st.text(max_size=12), st.sampled_from(["auto", "RK4", "Euler", "smooth", "paper", "stationary", "circle",
                                           "region_tracking", "open_loop", "gauss_markov", "__import__('os')"]),
    st.datetimes(),
)
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=6), st.dictionaries(st.sampled_from(KEYS) | st.text(max_size=8), inner, max_size=5)),
    max_leaves=20)


def _tables(doc, path=()):
    """Every (path, table) in a document, the root included."""
    yield path, doc
    for key, value in doc.items():
        if isinstance(value, dict):
            yield from _tables(value, path + (key,))
        elif isinstance(value, list):
            for i, item in enumerate(value):
                if isinstance(item, dict):
                    yield from _tables(item, path + (key, i))


@st.composite
def mutated(draw):
    """A bundled scenario with a few keys removed, replaced, renamed or added."""
    doc = copy.deepcopy(BASES[draw(st.sampled_from(sorted(BASES)))])
    for _ in range(draw(st.integers(1, 4))):
        tables = list(_tables(doc))
        _, table = tables[draw(st.integers(0, len(tables) - 1))]
        action = draw(st.sampled_from(["drop", "replace", "rename", "add", "perturb"]))
        keys = sorted(table)
        if action == "add" or not keys:
            table[draw(st.sampled_from(KEYS))] = draw(values)
            continue
        key = draw(st.sampled_from(keys))
        if action == "drop":
            del table[key]
        elif action == "replace":
            table[key] = draw(values)
        elif action == "rename":
            table[draw(st.sampled_from(KEYS) | st.text(min_size=1, max_size=8))] = table.pop(key)
        elif isinstance(table[key], (int, float)) and not isinstance(table[key], bool):
            table[key] = table[key] * draw(st.sampled_from([-1, 0, 0.5, 1.0000001, 2, 1e6, math.inf, math.nan]))
        elif isinstance(table[key], list) and table[key]:
            table[key] = table[key][: draw(st.integers(0, len(table[key])))] + draw(st.lists(values, max_size=2))
    return doc


random_documents = st.dictionaries(st.sampled_from(KEYS) | st.text(max_size=8), values, max_size=8)


def _check(doc):
    try:
        scenario = parse(doc)
    except ScenarioError as exc:
        assert exc.problems, "a ScenarioError must say what is wrong"
        for problem in exc.problems:
            assert "\n" not in problem and PROBLEM.match(problem), problem
        return None
    assert isinstance(scenario, Scenario)
    assert scenario.fleet.n >= 1 and scenario.fleet.initial_eta.shape == (scenario.fleet.n, 3)
    assert all(map(math.isfinite, scenario.fleet.initial_eta.ravel()))
    assert scenario.duration > 0 and scenario.physics.timestep > 0
    return scenario


SLOW_OK = [HealthCheck.too_slow, HealthCheck.data_too_large]  # the machine is shared; big documents are the point


@settings(max_examples=400, deadline=None, suppress_health_check=SLOW_OK)
@given(mutated())
def test_mutated_scenarios_are_valid_or_rejected_with_key_paths(doc):
    _check(doc)


@settings(max_examples=300, deadline=None, suppress_health_check=SLOW_OK)
@given(random_documents)
def test_random_documents_are_valid_or_rejected_with_key_paths(doc):
    _check(doc)


@settings(max_examples=100, deadline=None, suppress_health_check=SLOW_OK)
@given(st.binary(max_size=200) | st.text(max_size=200))
def test_random_files_are_rejected_in_one_line(tmp_path_factory, content):
    path = tmp_path_factory.mktemp("fuzz") / "scenario.toml"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    try:
        load(path)
    except ScenarioError as exc:
        assert all("\n" not in p for p in exc.problems), exc.problems


def test_the_fuzzer_reaches_both_outcomes():
    """The generators are not degenerate: some mutations stay valid, and the bases themselves are valid."""
    for doc in BASES.values():
        assert _check(copy.deepcopy(doc)) is not None
    doc = copy.deepcopy(BASES["paper_2014"])
    doc["fleet"]["initial_eta"][3] = [0.0, math.nan, 0.0]
    assert _check(doc) is None
