"""A run folder: what one run leaves behind, written in one place for ``cybership-harness run`` and a campaign's
``runs/<id>/``.

* ``scenario.toml``: the scenario as it ran, its overrides written in (:func:`scenario_copy`), so that ``run`` on
  it repeats the run bit for bit;
* ``summary.json``: the verdicts, what was not judged and why, the controller, the metrics;
* ``trajectory.npz``: the sampled trajectory (:class:`harness.loop.env.Trajectory`);
* ``timing.json``: wall times (not repeatable; ``run`` only);
* ``recording.rrd``: the rerun recording, when one is made (:mod:`harness.outputs.recording`).

Every file is written atomically (:mod:`harness.files`): a crash never leaves half a file. They are read back by
:func:`harness.outputs.results.load_run`.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

from harness.files import atomic_path, write_json_atomic

#: Every file a run folder can hold.
FILES = ("scenario.toml", "summary.json", "trajectory.npz", "timing.json", "recording.rrd")


def write_run(folder: Path, scenario_text: str, summary: dict, trajectory, timing: dict | None = None) -> list[Path]:
    """Write a run's files into ``folder`` (which exists): the scenario's text, the summary, the trajectory (a
    :class:`harness.loop.env.Trajectory`) and, when given, the timing. Returns the paths written."""
    with atomic_path(folder / "scenario.toml") as tmp:
        tmp.write_text(scenario_text)
    trajectory.save(folder / "trajectory.npz")
    write_json_atomic(folder / "summary.json", summary)
    written = [folder / "trajectory.npz", folder / "summary.json"]
    if timing is not None:
        write_json_atomic(folder / "timing.json", timing)
        written.append(folder / "timing.json")
    return written


def scenario_copy(scenario, controller: str | None = None, folder: Path | None = None) -> str:
    """The scenario file as run: the --vessels, --duration and --seed overrides replace their lines (or add one), and
    --controller replaces the [controller] section. A python factory's module found beside the scenario file or in
    the current folder gets that folder, absolute, in ``controller.path``, so that the copy runs from anywhere. The
    text is checked by reading it back: when it does not give the document that ran (an unusual layout), the whole
    document is written out instead, without the comments."""
    import tomli_w

    from harness.scenarios.scenario import with_controller, with_vessels

    text = Path(scenario.source).read_text(encoding="utf-8")
    document = tomllib.loads(text)
    lattice = document.get("fleet", {}).get("lattice")
    if isinstance(lattice, dict) and lattice.get("count") != scenario.fleet.n:
        document = with_vessels(document, scenario.fleet.n)
        text = re.sub(r"(?m)^(\s*lattice\s*=.*count\s*=\s*)\d+", rf"\g<1>{scenario.fleet.n}", text, count=1)
    if document.get("duration") != scenario.duration:
        document["duration"] = scenario.duration
        line = f"duration = {scenario.duration!r}  # set by cybership-harness run --duration"
        text = re.sub(r"(?m)^duration\s*=.*$", line, text, count=1)
    if document.get("seed", 0) != scenario.seed:
        document["seed"] = scenario.seed
        line = f"seed = {scenario.seed}  # set by cybership-harness run --seed"
        if re.search(r"(?m)^seed\s*=", text):
            text = re.sub(r"(?m)^seed\s*=.*$", line, text, count=1)
        else:  # top-level keys go before the first table: the file's first line will do
            text = line + "\n" + text
    if controller is not None:
        document, _ = with_controller(document, controller, scenario.source)
    if folder is not None:
        document["controller"] = {**document["controller"], "path": [str(folder)]}
    if controller is not None or folder is not None:
        why = "--controller" if controller is not None else "run (controller.path: where the factory was found)"
        text = replace_table(text, "controller", f"# set by cybership-harness {why}\n"
                              + tomli_w.dumps({"controller": document["controller"]}))
    try:
        if tomllib.loads(text) == document:
            return text
    except tomllib.TOMLDecodeError:
        pass
    return f"# {scenario.source} as run by cybership-harness (overrides written in)\n" + tomli_w.dumps(document)


_HEADER = re.compile(r'^\s*\[\[?\s*([A-Za-z0-9_."\- ]+?)\s*\]\]?\s*(#.*)?$')


def replace_table(text: str, name: str, replacement: str) -> str:
    """``text`` with the table ``[name]`` and its subtables ``[name.*]`` replaced by ``replacement`` (appended when
    there is none). Only as good as the layout is plain; the caller reads the result back to check it."""
    lines = text.splitlines(keepends=True)
    kept, inside, placed = [], False, False
    for line in lines:
        header = _HEADER.match(line)
        if header:
            table = header.group(1).replace(" ", "")
            inside = table == name or table.startswith(name + ".")
            if inside and not placed:
                kept.append(replacement if replacement.endswith("\n") else replacement + "\n")
                placed = True
        if not inside:
            kept.append(line)
    if not placed:
        kept.append("\n" + replacement)
    return "".join(kept)
