"""A griffe extension: the code's docstrings are written for Sphinx; this makes them read well in mkdocstrings.

* A role, ``:mod:`harness.x```, ``:class:`Scenario```, ``:func:`~harness.x.f```, ``:meth:`Observations.vessel```,
  ``:data:`...```, ``:attr:`...``` (``:obj:``, ``:exc:`` too), becomes a code span that links to the object's API
  page when one renders it, and stays a plain code span when none does. A name relative to the docstring's scope
  (``Scenario`` in :mod:`harness.scenarios.scenario`) is resolved to its full path first; ``~`` shows the last part
  only, as in Sphinx. The link is an *optional* autorefs reference, so a name no page documents never fails
  ``mkdocs build --strict``.
* A literal block introduced by ``::`` becomes a fenced code block (Python, unless it reads like TOML).
* An attribute documented by Sphinx's ``#:`` comments (the lines just above it, or one after it on its line) gets
  them as its docstring, so module constants such as ``controllers.base.PARAMETER_TYPES`` have an entry.

Loaded by ``mkdocs.yml`` (``plugins: mkdocstrings: handlers: python: options: extensions``).
"""

from __future__ import annotations

import re
import textwrap

import griffe

ROLE = re.compile(r":(?:py:)?(?P<role>mod|class|func|meth|data|attr|obj|exc|const):`(?P<target>[^`]+)`")
TOP = ("harness", "controllers", "benchmarks", "tests")


def _full_path(obj: griffe.Object, name: str) -> str:
    if name.split(".")[0] in TOP:
        return name
    head, _, rest = name.partition(".")
    scope = obj
    while scope is not None:
        try:
            found = scope.resolve(head)
        except (griffe.NameResolutionError, AttributeError, KeyError):
            found = None
        if found:
            return found + ("." + rest if rest else "")
        scope = scope.parent
    return name


def _role(obj: griffe.Object, match: re.Match) -> str:
    target = re.sub(r"\s+", "", match["target"])
    short = target.startswith("~")
    target = target.lstrip("~")
    if "<" in target and target.endswith(">"):  # :func:`title <target>`
        title, _, target = target[:-1].partition("<")
        title = title.strip()
    else:
        title = target.rsplit(".", 1)[-1] if short else target
    if match["role"] in ("func", "meth") and not title.endswith(")"):
        title += "()"
    identifier = _full_path(obj, target)
    return f'<autoref identifier="{identifier}" optional><code>{title}</code></autoref>'


def _literal_blocks(text: str) -> str:
    """``Text::`` then an indented block: a fenced block, the ``::`` made a colon (or dropped, on a line of its own)."""
    lines = text.splitlines()
    out, i = [], 0
    while i < len(lines):
        line = lines[i]
        if line.rstrip().endswith("::") and not line.lstrip().startswith((">>>", "|")):
            stripped = line.rstrip()[:-2].rstrip()
            if stripped:
                out.append(stripped + ":")
            j = i + 1
            while j < len(lines) and not lines[j].strip():
                j += 1
            indent = len(lines[j]) - len(lines[j].lstrip()) if j < len(lines) else 0
            base = len(line) - len(line.lstrip())
            if j < len(lines) and indent > base:
                k = j
                while k < len(lines) and (not lines[k].strip() or len(lines[k]) - len(lines[k].lstrip()) > base):
                    k += 1
                while k > j and not lines[k - 1].strip():
                    k -= 1
                block = textwrap.dedent("\n".join(lines[j:k]))
                language = "toml" if re.search(r"^\s*\[[\w.\[\]]+\]\s*$|^\w+ = ", block, re.MULTILINE) and \
                    "import " not in block else "python"
                out += ["", " " * base + f"```{language}"] + [" " * base + b if b else "" for b in block.splitlines()]
                out += [" " * base + "```", ""]
                i = k
                continue
        out.append(line)
        i += 1
    return "\n".join(out)


def rewrite(obj: griffe.Object, text: str) -> str:
    return ROLE.sub(lambda m: _role(obj, m), _literal_blocks(text))


def _comment_docstring(obj: griffe.Object) -> str | None:
    """The ``#:`` comment of an attribute: the block of lines just above its first line, or the one on that line."""
    try:
        lines = obj.module.lines
    except (AttributeError, KeyError, ValueError):
        return None
    if not lines or not obj.lineno or obj.lineno > len(lines):
        return None
    first = lines[obj.lineno - 1]
    indent = first[: len(first) - len(first.lstrip())]
    block, i = [], obj.lineno - 2
    while i >= 0 and lines[i].startswith(indent + "#:"):
        block.insert(0, lines[i][len(indent) + 2:].strip())
        i -= 1
    if not block and "  #: " in first:
        block = [first.split("  #: ", 1)[1].strip()]
    return "\n".join(block) or None


class SphinxRoles(griffe.Extension):
    """Rewrites every docstring of a package once it is loaded (see the module docstring)."""

    def on_package(self, *, pkg: griffe.Module, **kwargs) -> None:
        self._walk(pkg, set())

    def _walk(self, obj: griffe.Object, seen: set) -> None:
        if obj.path in seen:
            return
        seen.add(obj.path)
        if obj.is_attribute and obj.docstring is None and (text := _comment_docstring(obj)):
            obj.docstring = griffe.Docstring(text, lineno=obj.lineno, parent=obj)
        if obj.docstring is not None:
            obj.docstring.value = rewrite(obj, obj.docstring.value)
        for member in obj.members.values():
            if not member.is_alias:
                self._walk(member, seen)
