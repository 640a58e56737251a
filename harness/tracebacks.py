"""The traceback of the code under test: what a researcher needs when their controller, factory or plugin raises.

The harness calls the user's code (a factory, ``reset``, ``act``, a plugin's import) from deep inside its own loop.
A plain traceback would bury the user's two frames under the harness's twenty; a one-line message (what the run
reports) shows neither file nor line. :func:`user_traceback` keeps the user's frames and collapses each run of the
harness's own frames into one line, and :func:`full_traceback` keeps everything, for ``error.txt`` and ``--debug``.

A frame is the harness's when its file is inside the ``harness`` package (:data:`HARNESS`); Python's import system
(``importlib``) between the harness and a module that fails to import is collapsed too. Everything else (the user's
modules, the bundled controllers, numpy, the rest of the standard library) is shown, since a controller's error is
often raised inside numpy by the controller's own call.
"""

from __future__ import annotations

import traceback
from pathlib import Path

#: The folder of the harness package: frames from files below it are collapsed.
HARNESS = Path(__file__).resolve().parent


def _is_harness(filename: str) -> bool:
    try:
        return HARNESS in Path(filename).resolve().parents
    except (OSError, ValueError):
        return False


def _is_import_machinery(filename: str) -> bool:
    """Python's import system (``importlib``, frozen or not): what stands between the harness's import of the user's
    module, or of a plugin's entry point, and the user's line that raised."""
    if filename.startswith("<frozen importlib"):
        return True
    import importlib

    try:
        return Path(importlib.__file__).resolve().parent in Path(filename).resolve().parents
    except (OSError, ValueError):
        return False


def _hidden(filename: str) -> str | None:
    """Which kind of frame is collapsed: the harness's, or the import system's; None for a frame that is shown."""
    return "harness" if _is_harness(filename) else "import" if _is_import_machinery(filename) else None


def full_traceback(exc: BaseException) -> str:
    """Every frame of ``exc``'s traceback, chained exceptions included, as Python prints it."""
    return "".join(traceback.format_exception(exc))


def user_traceback(exc: BaseException) -> str:
    """``exc``'s traceback with each run of the harness's own frames collapsed to one line, chained exceptions
    included (each with its own frames collapsed)."""
    te = traceback.TracebackException.from_exception(exc)
    return "".join(_format(te, set()))


def _format(te: traceback.TracebackException, seen: set) -> list[str]:
    if id(te) in seen:
        return []
    seen.add(id(te))
    lines: list[str] = []
    if te.__cause__ is not None:
        lines += _format(te.__cause__, seen)
        lines.append("\nThe above exception was the direct cause of the following exception:\n\n")
    elif te.__context__ is not None and not te.__suppress_context__:
        lines += _format(te.__context__, seen)
        lines.append("\nDuring handling of the above exception, another exception occurred:\n\n")
    frames = list(te.stack)
    if frames:
        lines.append("Traceback (most recent call last):\n")
    hidden: list[str] = []
    for frame in frames:
        kind = _hidden(frame.filename)
        if kind is not None:
            hidden.append(kind)
            continue
        if hidden:
            lines.append(_collapsed(hidden))
            hidden = []
        lines += traceback.StackSummary.from_list([frame]).format()
    if hidden:
        lines.append(_collapsed(hidden))
    lines += list(te.format_exception_only())
    return lines


def _collapsed(kinds: list[str]) -> str:
    count = len(kinds)
    what = " and ".join(name for kind, name in (("harness", "cybership-harness"), ("import", "Python's import system"))
                        if kind in kinds)
    return f"  [{count} frame{'s' if count > 1 else ''} of {what}; --debug shows them]\n"


def _is_library(filename: str) -> bool:
    """A frame of the standard library or of numpy/scipy: shown, but not where the user's code raised."""
    import sysconfig

    roots = [Path(sysconfig.get_paths()["stdlib"]).resolve()]
    for name in ("numpy", "scipy"):
        module = __import__("sys").modules.get(name)
        if module is not None and getattr(module, "__file__", None):
            roots.append(Path(module.__file__).resolve().parent)
    try:
        path = Path(filename).resolve()
    except (OSError, ValueError):
        return False
    return any(root in path.parents for root in roots)


def user_frame(exc: BaseException) -> str | None:
    """Where the user's code raised: ``file:line in function`` of the innermost frame that is neither the harness's
    nor the standard library's or numpy's (a controller's error is often raised inside numpy by its own call), or
    None when there is none."""
    frames = [f for f in traceback.extract_tb(exc.__traceback__)
              if _hidden(f.filename) is None and not _is_library(f.filename)]
    if not frames:
        return None
    f = frames[-1]
    return f"{f.filename}:{f.lineno} in {f.name}"


def user_frames(exc: BaseException) -> int:
    """How many of ``exc``'s frames are shown by :func:`user_traceback`."""
    return sum(_hidden(f.filename) is None for f in traceback.extract_tb(exc.__traceback__))
