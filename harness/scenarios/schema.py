"""The scenario schema engine: typed fields, their conversion, and the walk over a TOML document.

It knows nothing of ships. A table of :class:`Field` (:data:`harness.scenarios.fields.FIELDS`) declares every key with its type,
unit, default and meaning; :func:`read` walks a parsed TOML document against such a table and returns the converted
values, or raises a :class:`ScenarioError` holding one line per problem, each starting with its TOML key path
(``fleet.initial_eta[3]: ...``). Unknown keys get the nearest valid key as a suggestion, keys of another kind are
named as unused, and nothing is evaluated: values are TOML data. :func:`fields_markdown` renders the same table
for the docs.
"""

from __future__ import annotations

import difflib
import json
import math
import re
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

REQUIRED = object()
INVALID = object()  # a value that failed validation (its problem is already reported)


class ScenarioError(Exception):
    """One or more problems with a scenario, each a line ``key.path: message``.

    ``error`` is the exception the user's code raised, when the problem is that (a factory or a plugin's import): its
    tracebacks are kept as text (:mod:`harness.tracebacks`), the user's frames in ``user_traceback`` and every frame
    in ``full_traceback``, for the command to show below the line."""

    def __init__(self, problems: list[str], source: str | None = None, error: BaseException | None = None):
        self.problems = list(problems)
        self.source = source
        self.user_traceback = self.full_traceback = self.where = None
        if error is not None:
            from harness.tracebacks import full_traceback, user_frame, user_traceback

            self.user_traceback, self.full_traceback = user_traceback(error), full_traceback(error)
            self.where = user_frame(error)  # file:line in function, where the user's code raised
        prefix = f"{source}: " if source else ""
        # a problem with a command-line option (--duration, --param k1) is the option's, never the file's
        super().__init__("\n".join(("" if p.startswith("--") else prefix) + p for p in self.problems))


class AnyKindBut(tuple):
    """The kinds of a ``Field.when`` that are not listed: ``"x" in AnyKindBut(("a", "b"))`` is True for x != a, b."""

    def __contains__(self, kind) -> bool:
        return isinstance(kind, str) and not tuple.__contains__(self, kind)

    def describe(self) -> str:
        return "kinds other than " + ", ".join(map(repr, tuple.__iter__(self)))


@dataclass(frozen=True)
class Field:
    """One scenario key. ``when`` = (selector key, kinds) limits it to sections of those kinds.

    ``choices`` is a tuple of allowed values, or a function returning one (for choices known only at run time, like
    the registered controllers).
    """

    key: str
    type: str  # float | int | str | bool | vec2 | vec3 | rows3 | vec3_or_rows3 | segments | components | lattice
    #            | radius | table | factory | paths | any
    default: Any = REQUIRED
    unit: str = ""
    doc: str = ""
    choices: tuple | Callable[[], tuple] = ()
    positive: bool = False
    nonnegative: bool = False
    when: tuple[str, tuple[str, ...]] | None = None
    default_doc: str | None = None  # how the default reads in the docs, when it is derived

    @property
    def section(self) -> str:
        return self.key.rpartition(".")[0]

    @property
    def name(self) -> str:
        return self.key.rpartition(".")[2]


def _kinds_text(kinds) -> str:
    return kinds.describe() if isinstance(kinds, AnyKindBut) else ", ".join(map(repr, kinds))


# --- conversion of single values ----------------------------------------------------------------------------------


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _vec3(value, path: str, problems: list[str]):
    if not isinstance(value, list) or len(value) != 3 or not all(_is_number(x) for x in value):
        problems.append(f"{path}: expected 3 numbers, got {_show(value)}")
        return None
    if not all(math.isfinite(x) for x in value):
        problems.append(f"{path}: expected finite numbers, got {_show(value)}")
        return None
    return [float(x) for x in value]


def _rows3(value, path: str, problems: list[str]):
    if not isinstance(value, list) or len(value) == 0:
        problems.append(f"{path}: expected a non-empty list of rows of 3 numbers, got {_show(value)}")
        return None
    rows = [_vec3(row, f"{path}[{i}]", problems) for i, row in enumerate(value)]
    return None if any(r is None for r in rows) else np.array(rows, dtype=float)


def _show(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def convert(f: Field, value, path: str, problems: list[str]):
    """``value`` converted as field ``f`` takes it, or None with its problem appended (one line, starting with
    ``path``)."""
    return _convert(f, value, path, problems)


def _convert(f: Field, value, path: str, problems: list[str]):
    t = f.type
    if t == "any":
        return value
    if t == "float":
        if not _is_number(value) or not math.isfinite(value):
            problems.append(f"{path}: expected a finite number{_unit(f)}, got {_show(value)}")
            return None
        value = float(value)
    elif t == "int":
        if not isinstance(value, int) or isinstance(value, bool):
            problems.append(f"{path}: expected an integer, got {_show(value)}")
            return None
    elif t == "str":
        if not isinstance(value, str):
            problems.append(f"{path}: expected a string, got {_show(value)}")
            return None
    elif t == "bool":
        if not isinstance(value, bool):
            problems.append(f"{path}: expected true or false, got {_show(value)}")
            return None
    elif t == "lattice":
        if not isinstance(value, dict):
            problems.append(f"{path}: expected a table {{ count, spacing }}, got {_show(value)}")
            return None
        for k in value:
            if k not in ("count", "spacing"):
                problems.append(_unknown(f"{path}.{_bare(k)}", k, ["count", "spacing"]))
        count, spacing = value.get("count"), value.get("spacing", 2.0)
        if not isinstance(count, int) or isinstance(count, bool) or count < 1:
            problems.append(f"{path}.count: expected an integer >= 1, got {_show(count)}")
            return None
        if not (_is_number(spacing) and math.isfinite(spacing) and spacing > 0):
            problems.append(f"{path}.spacing: expected a number > 0 (m), got {_show(spacing)}")
            return None
        return {"count": count, "spacing": float(spacing)}
    elif t == "radius":
        if value == "auto":
            return value
        if not _is_number(value) or not math.isfinite(value) or not value > 0:
            problems.append(f"{path}: expected a number > 0 (m) or \"auto\", got {_show(value)}")
            return None
        return float(value)
    elif t == "vec2":
        if not isinstance(value, list) or len(value) != 2 or not all(_is_number(x) and math.isfinite(x) for x in value):
            problems.append(f"{path}: expected 2 finite numbers, got {_show(value)}")
            return None
        return [float(x) for x in value]
    elif t == "vec3":
        return _vec3(value, path, problems)
    elif t == "rows3":
        return _rows3(value, path, problems)
    elif t == "vec3_or_rows3":
        if isinstance(value, list) and value and all(isinstance(r, list) for r in value):
            return _rows3(value, path, problems)
        v = _vec3(value, path, problems)
        return None if v is None else np.array(v)
    elif t == "segments":
        return _segments(value, path, problems)
    elif t == "components":
        return _components(value, path, problems)
    elif t == "requirements":
        return _requirements(value, path, problems)
    elif t == "table":
        return _keywords(value, path, problems)
    elif t == "names":  # a list of names, each one of the choices, none twice
        choices = f.choices() if callable(f.choices) else f.choices
        if not isinstance(value, list) or not all(isinstance(x, str) for x in value):
            problems.append(f"{path}: expected a list of names ({', '.join(map(repr, choices))}), got {_show(value)}")
            return None
        bad = False
        for i, x in enumerate(value):
            if x not in choices:
                problems.append(f"{path}[{i}]: must be one of {', '.join(map(repr, choices))}, got {x!r}"
                                f"{suggest(x, list(choices))}")
                bad = True
            elif x in value[:i]:
                problems.append(f"{path}[{i}]: {x!r} is named twice")
                bad = True
        return None if bad else tuple(value)
    elif t == "paths":
        if not isinstance(value, list) or not all(isinstance(x, str) and x for x in value):
            problems.append(f"{path}: expected a list of folder names, got {_show(value)}")
            return None
        return tuple(value)
    elif t == "factory":
        if not isinstance(value, str) or not FACTORY.fullmatch(value):
            problems.append(f"{path}: expected 'package.module:callable', got {_show(value)}")
            return None
    else:  # pragma: no cover - a schema bug
        raise AssertionError(t)
    choices = f.choices() if callable(f.choices) else f.choices
    if choices and value not in choices:
        hint = suggest(str(value), [str(c) for c in choices])
        problems.append(f"{path}: must be one of {', '.join(map(repr, choices))}, got {_show(value)}{hint}")
        return None
    if f.positive and not value > 0:
        problems.append(f"{path}: must be > 0{_unit(f)}, got {value!r}")
        return None
    if f.nonnegative and not value >= 0:
        problems.append(f"{path}: must be >= 0, got {value!r}")
        return None
    return value


def _unit(f: Field) -> str:
    return f" ({f.unit})" if f.unit else ""


def _table_items(value, path: str, allowed: dict[str, bool], problems: list[str]):
    """The (index, table) items of a list of inline tables, with unknown and missing keys and non-tables reported
    (allowed: key -> required); None when the value is not a non-empty list or any item is not a table."""
    if not isinstance(value, list) or len(value) == 0:
        problems.append(f"{path}: expected a non-empty list of tables, got {_show(value)}")
        return None
    items, ok = [], True
    for i, item in enumerate(value):
        p = f"{path}[{i}]"
        if not isinstance(item, dict):
            problems.append(f"{p}: expected a table like {{ {', '.join(allowed)} }}, got {_show(item)}")
            ok = False
            continue
        for k in item:
            if k not in allowed:
                problems.append(_unknown(f"{p}.{_bare(k)}", k, list(allowed)))
        for k, required in allowed.items():
            if required and k not in item:
                problems.append(f"{p}.{k}: missing")
        items.append((i, item))
    return items if ok else None


def _segments(value, path: str, problems: list[str]):
    """Open-loop segments: ``{ start, tau = [X, Y, N] }`` (N, N, N m), or ``{ start, command = [n1, n2, n3, delta1,
    delta2] }`` (rev/s, rad) for thrusters; one of the two in every segment, the same in all."""
    items = _table_items(value, path, {"start": True, "tau": False, "command": False}, problems)
    if items is None:
        return None
    out, ok, kinds = [], True, set()
    for i, item in items:
        start = item.get("start")
        bad_start = "start" in item and not (_is_number(start) and math.isfinite(start) and start >= 0)
        if bad_start:
            problems.append(f"{path}[{i}].start: expected a time >= 0 (s), got {_show(start)}")
        given = [k for k in ("tau", "command") if k in item]
        if len(given) != 1:
            problems.append(f"{path}[{i}]: expected one of tau = [X, Y, N] or command = [n1, n2, n3, delta1, delta2]"
                            f"{', not both' if given else ''}")
            ok = False
            continue
        kinds.add(given[0])
        if given[0] == "tau":
            values = _vec3(item["tau"], f"{path}[{i}].tau", problems)
        else:
            values = item["command"]
            if not (isinstance(values, list) and len(values) == 5 and all(_is_number(x) and math.isfinite(x)
                                                                            for x in values)):
                problems.append(f"{path}[{i}].command: expected 5 finite numbers [n1, n2, n3 (rev/s), delta1, delta2 "
                                f"(rad)], got {_show(values)}")
                values = None
            else:
                values = [float(x) for x in values]
        if values is None or "start" not in item or bad_start:
            ok = False
            continue
        out.append((float(start), values))
    if len(kinds) > 1:
        problems.append(f"{path}: every segment gives tau, or every segment gives command, not a mix")
        return None
    if not ok:
        return None
    for i in range(1, len(out)):
        if out[i][0] <= out[i - 1][0]:
            problems.append(
                f"{path}[{i}].start: segments must be in increasing order of start, but {out[i][0]} follows "
                f"{out[i - 1][0]}"
            )
            return None
    return out


def _components(value, path: str, problems: list[str]):
    items = _table_items(value, path, {"amplitude": True, "omega": True, "phase": False}, problems)
    if items is None:
        return None
    out, ok = [], True
    for i, item in items:
        amp = _convert(Field("amplitude", "vec3_or_rows3"), item["amplitude"], f"{path}[{i}].amplitude", problems) if "amplitude" in item else None
        omega = item.get("omega")
        if "omega" in item and not (_is_number(omega) and math.isfinite(omega)):
            problems.append(f"{path}[{i}].omega: expected a finite number (rad/s), got {_show(omega)}")
            omega = None
        phase = (
            _convert(Field("phase", "vec3_or_rows3"), item["phase"], f"{path}[{i}].phase", problems)
            if "phase" in item
            else np.zeros(3)
        )
        if amp is None or omega is None or phase is None:
            ok = False
            continue
        out.append({"amplitude": amp, "omega": float(omega), "phase": phase})
    return out if ok else None


#: A requirement's name: what a verdict, a results column and a JUnit case are called.
REQUIREMENT_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def _requirements(value, path: str, problems: list[str]):
    """``[[requirements]]``: tables of name, formula (STL, checked against the scenario's signals later), an
    optional description and ``guide`` (true: judged and shown, never claimed); names unique identifiers. Returns a
    list of dicts."""
    items = _table_items(value, path, {"name": True, "formula": True, "description": False, "guide": False}, problems)
    if items is None:
        return None
    out, ok = [], True
    for i, item in items:
        where = f"{path}[{i}]"
        name, formula, description = item.get("name"), item.get("formula"), item.get("description", "")
        for key, v in (("name", name), ("formula", formula), ("description", description)):
            if key in item and not isinstance(v, str):
                problems.append(f"{where}.{key}: expected a string, got {_show(v)}")
                ok = False
        if not ok or "name" not in item or "formula" not in item:
            ok = False
            continue
        guide = item.get("guide", False)
        if not isinstance(guide, bool):
            problems.append(f"{where}.guide: expected true or false, got {_show(guide)}")
            ok = False
        if not REQUIREMENT_NAME.fullmatch(name):
            problems.append(f"{where}.name: expected an identifier (letters, digits and _), got {name!r}")
            ok = False
        out.append({"name": name, "formula": formula, "description": description, **({"guide": True} if guide
                                                                                        else {})})
    return out if ok else None


#: ``package.module:callable``, the way entry points name an object.
FACTORY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*:[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*")


def _keywords(value, path: str, problems: list[str]):
    """A table whose keys become keyword arguments: any TOML values, keys that are Python identifiers."""
    if not isinstance(value, dict):
        problems.append(f"{path}: expected a table of keyword arguments, got {_show(value)}")
        return None
    bad = [k for k in value if not (isinstance(k, str) and k.isidentifier()) or k.startswith("__")]
    for k in bad:
        problems.append(f"{path}.{_bare(k)}: not usable as a keyword argument (a Python identifier is needed)")
    return None if bad else dict(value)


def suggest(word: str, options: list[str]) -> str:
    """`` (did you mean 'x'?)`` for the nearest option, ignoring case, or an empty string."""
    lowered = {o.lower(): o for o in options}
    close = difflib.get_close_matches(word.lower(), list(lowered), n=1, cutoff=0.6)
    return f" (did you mean {lowered[close[0]]!r}?)" if close else ""


def _bare(key: str) -> str:
    """A key as TOML writes it in a dotted path: bare when it can be, else quoted (so a path stays one line)."""
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else json.dumps(key)


def _unknown(path: str, key: str, valid: list[str]) -> str:
    return f"{path}: unknown key{suggest(key, valid)}"


def check_multiple(value: float, base: float, key: str, base_key: str) -> list[str]:
    ratio = value / base
    if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
        return [f"{key}: must be a positive multiple of {base_key} = {base!r}, got {value!r}"]
    return []


# --- the document -------------------------------------------------------------------------------------------------


def active(f: Field, values: dict) -> bool:
    """Whether ``f`` applies, given the selectors read so far."""
    if f.when is None:
        return True
    selector, kinds = f.when
    return values.get(selector) in kinds


def read(document, fields: tuple[Field, ...], sections: tuple[str, ...], required_sections: tuple[str, ...],
         source: str | None = None) -> dict[str, Any]:
    """Every field of ``fields`` read from a parsed TOML ``document``: ``{key: value}`` with defaults filled in
    (arrays as numpy arrays), for the fields that apply. Raises :class:`ScenarioError` with every problem at once."""
    problems: list[str] = []
    if not isinstance(document, dict):
        raise ScenarioError(["expected a TOML table at the top level"], source)
    top = [f.key for f in fields if not f.section]
    for key, value in document.items():
        if key in sections:
            if not isinstance(value, dict):
                problems.append(f"{key}: expected a table [{key}], got {_show(value)}")
        elif key not in top:
            problems.append(_unknown(_bare(key), key, top + list(sections)))
    for section in required_sections:
        if section not in document:
            problems.append(f"{section}: missing section [{section}]")

    values: dict[str, Any] = {}
    # Selectors (kind keys) first, so that kind-specific keys know whether they apply.
    for f in sorted(fields, key=lambda f: f.when is not None):
        table = document if not f.section else document.get(f.section, {})
        if not isinstance(table, dict) or not active(f, values):
            continue
        if f.name in table:
            v = _convert(f, table[f.name], f.key, problems)
            values[f.key] = INVALID if v is None else v
        elif f.default is REQUIRED:
            if f.section in document or not f.section:  # a missing required section is reported once, above
                problems.append(f"{f.key}: missing{_unit(f)}: {f.doc}")
                values[f.key] = INVALID
        else:
            is_array = f.type in ("vec3", "vec3_or_rows3") and f.default is not None
            values[f.key] = np.array(f.default, dtype=float) if is_array else f.default

    for section in sections:
        table = document.get(section)
        if not isinstance(table, dict):
            continue
        known = [f for f in fields if f.section == section]
        used = [f.name for f in known if active(f, values)]
        for key in table:
            if key in used:
                continue
            other = [f for f in known if f.name == key]
            if other:
                selector, kinds = other[0].when
                if values.get(selector, INVALID) is INVALID:
                    continue  # the kind itself is wrong, and reported
                problems.append(f"{section}.{key}: not used with {selector.split('.')[-1]} = {values.get(selector)!r} "
                                f"(only with {_kinds_text(kinds)})")
            else:
                problems.append(_unknown(f"{section}.{_bare(key)}", key, [f.name for f in known]))

    if problems or any(v is INVALID for v in values.values()):
        raise ScenarioError(problems or ["invalid scenario"], source)
    return values


def fields_markdown(fields: tuple[Field, ...]) -> str:
    """A table of fields (key, meaning, unit, default), in Markdown, as the docs show it."""
    lines = ["| key | meaning | unit | default |", "|---|---|---|---|"]
    for f in fields:
        key = f"`{f.key}`"
        if f.when:
            kinds = f.when[1]
            key += f" (kind {'other than ' if isinstance(kinds, AnyKindBut) else ''}{', '.join(tuple.__iter__(kinds))})"
        lines.append(f"| {key} | {cell(f.doc)} | {cell(f.unit or '-')} | {cell(default_text(f))} |")
    return "\n".join(lines)


def cell(text: str) -> str:
    """Text as a Markdown table cell: a ``|`` inside it (``|n3| limit``) escaped."""
    return str(text).replace("|", "\\|")


def default_text(f: Field) -> str:
    """A field's default as the docs write it."""
    if f.default_doc is not None:
        return f.default_doc
    if f.default is REQUIRED:
        return "required"
    if f.default is None:
        return "none"
    if isinstance(f.default, str):
        return f'"{f.default}"' if f.default else '""'
    if isinstance(f.default, bool):
        return str(f.default).lower()
    if isinstance(f.default, tuple):
        return "[" + ", ".join(repr(x) for x in f.default) + "]"
    return repr(f.default)
