"""The ``cybership-harness`` command.

Exit codes (:data:`EXIT_CODES`), the same meaning in every command: 0 the question answered and nothing failed, 1 a
failure found (a claim, a campaign run, a counterexample that replays, a decision that does not hold), 2 invalid
input (a bad scenario, campaign, option or output folder), 3 no answer (a claim not judged, interrupted, runs lost,
a counterexample that did not replay, an undecided question), 130 interrupted before anything was written. Bad input is reported as one line per problem, never the harness's traceback; when the user's own
code raised (a factory, a plugin's import, the controller during a run), its traceback follows, with the harness's
frames collapsed (``--debug`` shows them all).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

DEFAULT_SCENARIO = "paper_2014"
EXIT_OK, EXIT_FAILED, EXIT_INVALID, EXIT_INCONCLUSIVE = 0, 1, 2, 3
DISTRIBUTION = "cybership-harness"  # this project's own distribution (the bundled controllers are in it)
#: Every exit code of every command, and what it means (``--help`` shows them; the docs have the table).
EXIT_CODES = {
    0: "the question answered, and nothing failed: every claim held (run), every run passed (campaign, compare), "
       "the whole budget searched with no counterexample (falsify), the decision 'holds' (--decide), the "
       "probability estimated (estimate)",
    1: "a failure found: a claim failed or a run faulted (diverged, raised, timed out); a campaign run failed or "
       "faulted; a counterexample found and replayed (falsify); the decision 'does not hold' (--decide)",
    2: "invalid input: the scenario, campaign, an option, the output folder, or a controller that cannot be made "
       "(one line each, nothing run)",
    3: "no answer, and nothing failed: a claim that applies could not be judged (inconclusive), Ctrl-C (what was "
       "finished is written), runs lost or met by the harness's own error, nothing judged, a counterexample that "
       "did not replay (the reason said), the decision undecided at the budget, an estimate stopped; never a pass",
    130: "interrupted by Ctrl-C outside a run (nothing was being written)",
}
_EPILOG = "exit codes:\n" + "\n".join(f"  {code:<4d}{meaning}" for code, meaning in EXIT_CODES.items())
_STATE = {"debug": False}  # --debug: every traceback frame, the harness's too


class InputError(Exception):
    """Bad input that is not in the scenario file (an option, the output folder)."""


def _parser() -> argparse.ArgumentParser:
    from harness.campaigns.campaign import RECORD_MODES
    from harness.campaigns.optimizers import DEFAULT as DEFAULT_OPTIMIZER

    formatter = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(
        prog="cybership-harness",
        description="MuJoCo physics-backed validation harness for multi-vessel CyberShip II controllers.",
        epilog=_EPILOG + "\n\ndocs: docs/index.md (mkdocs serve), or 'cybership-harness COMMAND --help'",
        formatter_class=formatter,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    parser.add_argument("--debug", action="store_true",
                        help="show every frame of a traceback from the code under test, the harness's too")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name: str, help: str, description: str):
        p = sub.add_parser(name, help=help, description=description, epilog=_EPILOG, formatter_class=formatter)
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                       help="show every frame of a traceback from the code under test, the harness's too")
        return p

    run = command("run", "run a scenario and write its results",
                  "Run one scenario: the controller drives the fleet on the MuJoCo truth model, every claim is "
                  "judged on every control step with a signed margin, and the run folder gets scenario.toml (as "
                  "run, complete), summary.json, trajectory.npz, signals.npz (what 'judge' reads), timing.json and "
                  "recording.rrd (and error.txt when the controller raised).")
    run.add_argument(
        "scenario",
        nargs="?",
        default=DEFAULT_SCENARIO,
        help=f"a scenario file, or the name of a bundled scenario (default: {DEFAULT_SCENARIO}; "
        "see 'cybership-harness scenarios')",
    )
    run.add_argument("--out", type=Path, help="output folder (default: runs/<name>-<date>-<time>)")
    run.add_argument("--duration", type=float, metavar="S", help="override the scenario's duration (s)")
    run.add_argument("--vessels", type=int, metavar="N", help="fleet size, for scenarios with a fleet.lattice")
    run.add_argument("--seed", type=int, metavar="K",
                     help="override the scenario's seed, which drives every random process: the disturbance, the "
                     "current, the waves' phases, the sensors' noise and the links' noise and losses")
    _time_limit_option(run, "the scenario's time_limit, else no limit")
    run.add_argument("--overwrite", action="store_true", help="allow --out to name a folder with an earlier run")
    run.add_argument("--no-recording", action="store_true", help="do not write recording.rrd")
    run.add_argument("--spawn", action="store_true", help="also stream the recording to a live rerun viewer")
    run.add_argument("--controller", metavar="MODULE:CALLABLE",
                     help="run this controller instead of the scenario's: a factory 'package.module:callable' "
                     "(kind python), or an installed plugin's name; the scenario's [controller.params] that it "
                     "declares go to it (the others are left out, with a warning)")
    _param_option(run)
    run.add_argument("--check-information-structure", action="store_true",
                     help="add the verdict information_structure: at --check-steps control steps, tau_i must not "
                     "change when any vessel outside G_i and H_i(t) changes state")
    run.add_argument("--check-steps", type=int, metavar="S", default=None,
                     help=f"control steps the information-structure check samples (default {_check_steps()})")
    run.add_argument("--check-window", type=int, metavar="K", default=None,
                     help="control steps before each sampled step that the information-structure check replays, "
                     f"catching a controller that remembers what it must not know (default {_check_window()}; 0: "
                     "the current observation alone)")
    run.add_argument("--junit", type=Path, metavar="FILE", help="also write the verdicts as JUnit XML (a test case "
                     "per verdict) for CI systems")
    run.add_argument("--loop", choices=("auto", "python"), default="auto",
                     help="auto (default): the native loop, one compiled call per control period, when the "
                     "controller declares a compiled step and the run allows it (timing.json says which ran and why); "
                     "python: always the Python loop (the same results, bit for bit; for stepping through a "
                     "controller in a debugger)")
    plot = command("plot", "write PNG figures of a run, like Figs. 4-6 of the paper (needs matplotlib)",
                   "Write PNG figures of a run folder: the trajectories with the region, the distances and the "
                   "margins, like Figs. 4-6 of the paper.")
    plot.add_argument("run_dir", type=Path, help="the folder of a run (holds trajectory.npz and scenario.toml)")
    conv = command("convergence", "the timestep convergence study",
                   "The timestep convergence study: a scenario at coarser timesteps against a fine reference, "
                   "positions and margins compared at every recorded sample.")
    conv.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO, help="a scenario file, or a bundled name")
    conv.add_argument("--reference", type=float, default=None, metavar="S",
                      help="the reference timestep (s; default 0.0005)")
    conv.add_argument("--timesteps", type=float, nargs="+", metavar="S",
                      help="the candidates (s; default: the control period / 1, 2, 4, 5, 10)")
    conv.add_argument("--tolerance", type=float, default=None, metavar="M",
                      help="largest position difference (m) and margin difference allowed (default 1e-4)")
    conv.add_argument("--duration", type=float, metavar="S", help="override the scenario's duration (s)")
    conv.add_argument("--vessels", type=int, metavar="N", help="fleet size, for scenarios with a fleet.lattice")
    camp = command("campaign", "run a campaign file's runs on Dask and write their table and statistics",
                   "Run a campaign file's sampled runs on Dask (local worker processes, or --scheduler's cluster) and "
                   "write results.parquet (a row per run), campaign.json (each claim's pass rate with its 95 % "
                   "Clopper-Pearson interval) and runs/<id>/ for every run. Interrupted work is kept: --resume "
                   "finishes it.")
    camp.add_argument("file", type=Path, help="a campaign file (see docs/campaigns.md)")
    camp.add_argument("--out", type=Path, required=True, help="output folder")
    camp.add_argument("--workers", type=int, metavar="N", help="local worker processes (default: one per core)")
    camp.add_argument("--scheduler", metavar="ADDRESS", help="run on an existing Dask cluster (tcp://host:port)")
    camp.add_argument("--resume", action="store_true", help="finish a campaign that was interrupted in --out")
    _param_option(camp)
    _time_limit_option(camp, _CAMPAIGN_LIMIT)
    camp.add_argument("--record", choices=RECORD_MODES, default="worst",
                      help="which runs get a recording.rrd in runs/<id>/ (default: worst, the 3 of smallest relative "
                      "margin)")
    camp.add_argument("--junit", type=Path, metavar="FILE", help="also write the verdicts as JUnit XML (a test case "
                      "per run and verdict)")
    camp.add_argument("--decide", metavar="QUESTION", help="stop once the question is decided: 'pass_rate >= P' "
                      "(Wald's sequential test on the runs in the campaign's order; exit 0 holds, 1 does not hold, "
                      "3 undecided at the budget)")
    camp.add_argument("--alpha", type=float, default=0.05, help="--decide: the chance of 'does not hold' when the "
                      "pass rate is P + indifference or more (default 0.05)")
    camp.add_argument("--beta", type=float, default=0.05, help="--decide: the chance of 'holds' when the pass rate "
                      "is P - indifference or less (default 0.05)")
    camp.add_argument("--indifference", type=float, default=0.05, help="--decide: how close to P a pass rate may "
                      "be without mattering (default 0.05)")
    _across_versions_option(camp)
    comp = command("compare", "run a campaign's samples once per controller, paired, and compare their pass rates",
                   "Run a campaign file's samples once per controller (the same samples for each: paired) and write "
                   "each controller's statistics and the paired counts to comparison.json.")
    comp.add_argument("file", type=Path, help="a campaign file (see docs/campaigns.md)")
    comp.add_argument("--controller", action="append", required=True, metavar="NAME",
                      help="a registered controller's name or 'package.module:callable'; give it twice or more")
    comp.add_argument("--out", type=Path, required=True, help="output folder")
    comp.add_argument("--workers", type=int, metavar="N", help="local worker processes (default: one per core)")
    comp.add_argument("--scheduler", metavar="ADDRESS", help="run on an existing Dask cluster (tcp://host:port)")
    comp.add_argument("--resume", action="store_true", help="finish a comparison that was interrupted in --out")
    _param_option(comp, " (every controller compared gets them)")
    _time_limit_option(comp, _CAMPAIGN_LIMIT)
    comp.add_argument("--record", choices=RECORD_MODES, default="worst",
                      help="which runs get a recording.rrd (default: worst, the 3 worst of each controller)")
    comp.add_argument("--junit", type=Path, metavar="FILE", help="also write the verdicts as JUnit XML")
    _across_versions_option(comp)
    est = command("estimate", "estimate a campaign's rare failure probability with OpenTURNS",
                  "Estimate P(margin <= 0) over the laws of a campaign file's [[vary]] axes (uniform, normal, "
                  "truncated_normal) by plain Monte Carlo, cross-entropy importance sampling or subset sampling "
                  "(OpenTURNS), the runs on Dask; write estimate.json (the probability, its 95 % interval and "
                  "coefficient of variation, the runs used) and evaluations.parquet (a row per run).")
    est.add_argument("file", type=Path, help="a campaign file: its [[vary]] axes are the random inputs")
    est.add_argument("--out", type=Path, required=True, help="output folder")
    est.add_argument("--method", choices=("monte_carlo", "cross_entropy", "subset"), default="cross_entropy",
                     help="the estimator (default cross_entropy)")
    est.add_argument("--budget", type=int, default=10000, metavar="K", help="at most K simulations (default 10000)")
    est.add_argument("--target-cov", type=float, default=0.1, metavar="C",
                     help="stop once the estimate's coefficient of variation is C or less (default 0.1)")
    est.add_argument("--objective", default="any", metavar="any|VERDICT|REQUIREMENT",
                     help="the margin whose sign is failure: any (the smallest relative margin; default), a claim "
                     "or a requirement")
    est.add_argument("--level-size", type=int, default=1000, metavar="N",
                     help="cross_entropy and subset: simulations per level (default 1000; about 100 x the axes' "
                     "elements with many axes)")
    est.add_argument("--seed", type=int, default=0, metavar="S", help="OpenTURNS's seed (default 0)")
    est.add_argument("--workers", type=int, metavar="N", help="local worker processes (default: one per core)")
    est.add_argument("--scheduler", metavar="ADDRESS", help="run on an existing Dask cluster (tcp://host:port)")
    _param_option(est)
    _time_limit_option(est, _CAMPAIGN_LIMIT)
    fals = command("falsify", "search a campaign's box for a run that breaks the claims",
                   "Search a campaign file's [[vary]] box for a run that breaks the claims (a registered optimiser: the default portfolio, CMA-ES, TPE, Halton, random, or a plugin's), "
                   "and write the counterexample as a scenario that replays, checked by replaying it in a fresh "
                   "process.")
    fals.add_argument("file", type=Path, help="a campaign file: its [[vary]] ranges are the search box")
    fals.add_argument("--out", type=Path, required=True, help="output folder")
    fals.add_argument("--budget", type=int, default=None, metavar="K",
                      help="the most evaluations (simulations) to spend (default 100)")
    fals.add_argument("--optimizer", default=DEFAULT_OPTIMIZER, metavar="NAME",
                      help=f"a registered optimiser (cybership-harness optimizers lists them; default "
                      f"{DEFAULT_OPTIMIZER}: uniform points with two corners, then local CMA-ES searches, one per signal, "
                      "chosen by a bandit)")
    fals.add_argument("--objective", default="any", metavar="any|VERDICT|REQUIREMENT[,...]",
                      help="minimise the smallest relative margin over the verdicts (any, the default), or one "
                      "verdict's margin: no_collision, connectivity, region_tracking, bounded, or a requirement's "
                      "robustness (a [[requirements]] name of the campaign or its scenario), or a set of them "
                      "separated by commas (the smallest relative margin; a run falsifies when any member fails)")
    fals.add_argument("--guide", metavar="REQUIREMENT[,...]", default=None,
                      help="requirements whose robustness the optimiser observes as signals that warn of a failure, "
                      "a failure of theirs falsifying nothing (default: the campaign file's guides)")
    fals.add_argument("--shrink", action=argparse.BooleanOptionalAction, default=True,
                      help="once a counterexample is found, move it toward the nominal scenario to the pass/fail "
                      "boundary (bisection on the segment, then per axis) and hand that over (default: on; "
                      "off with --minimise)")
    fals.add_argument("--shrink-tolerance", type=float, default=None, metavar="F",
                      help="how close to the boundary --shrink stops, as a fraction of each axis's range "
                      "(default 0.001)")
    fals.add_argument("--seed", type=int, default=0, metavar="S", help="the optimiser's seed (default 0)")
    fals.add_argument("--minimise", action="store_true",
                      help="spend the whole budget looking for the worst run (default: stop at the first falsifying "
                      "generation)")
    fals.add_argument("--workers", type=int, metavar="N", help="local worker processes (default: one per core)")
    fals.add_argument("--scheduler", metavar="ADDRESS", help="run on an existing Dask cluster (tcp://host:port)")
    _param_option(fals)
    _time_limit_option(fals, _CAMPAIGN_LIMIT)
    command("scenarios", "list the bundled scenarios", "List the bundled scenarios: name, fleet size, duration, "
            "description, and the file (a scenario of your own can extend one: extends = \"NAME\").")
    command("optimizers", "list the registered optimisers of falsify",
            "List the optimisers falsify --optimizer can name: the bundled ones and those installed distributions "
            "register under the entry-point group cybership_harness.optimizers (docs/falsification.md).")
    ctrls = command("controllers", "list the registered controllers, or one controller's parameters",
                    "List the registered controllers (the entry-point group cybership_harness.controllers), or with "
                    "--params one controller's parameter table.")
    ctrls.add_argument("--params", metavar="NAME", help="print the parameter table of a registered controller, or "
                       "of a factory 'package.module:callable' (what its [controller.params] take: type, unit, "
                       "default, meaning)")
    command("fields", "print the table of every scenario field (Markdown)",
            "Print the table of every scenario field, with its type, unit, default and meaning (Markdown).")
    sigs = command("signals", "list the signals requirements are written in: name, unit, meaning",
                   "List the signals a [[requirements]] formula can name (STL in RTAMT's syntax, time bounds in s): "
                   "name, unit, family and meaning. With SCENARIO, the names that scenario has (x_1 ... x_N, "
                   "distance_i_j, link_length_i_j of each initial link) and those it has not, with why.")
    sigs.add_argument("scenario", nargs="?", help="a scenario file, or the name of a bundled scenario: list the "
                      "signal names it has")
    sigs.add_argument("--vessels", type=int, metavar="N", help="fleet size, for scenarios with a fleet.lattice")
    jdg = command("judge", "judge a finished run folder (or a campaign's runs) again, without simulating",
                  "Judge a finished run folder again from what it wrote (scenario.toml and signals.npz), without "
                  "simulating: its own [[requirements]] (the margins of its summary.json, bit for bit), or those of "
                  "--requirements FILE. Writes the verdicts to RUN_DIR/judged.json (judged-2.json, ... when it "
                  "exists: nothing is overwritten). With a campaign folder and --requirements, every run of runs/ "
                  "that kept its signals.npz is judged, into CAMPAIGN_DIR/judged.parquet (a row per run).")
    jdg.add_argument("folder", type=Path, metavar="RUN_DIR|CAMPAIGN_DIR",
                     help="a run folder (scenario.toml, signals.npz), or a campaign folder (campaign.json, runs/)")
    jdg.add_argument("--requirements", type=Path, metavar="FILE",
                     help="a TOML file of [[requirements]] tables only (name, formula, description), judged instead "
                     "of the run's own")
    jdg.add_argument("--out", type=Path, metavar="FILE",
                     help="where the verdicts go (default: judged.json in RUN_DIR, judged.parquet in CAMPAIGN_DIR, "
                     "or judged-2, ... when taken); never an existing file")
    models = command("models", "check or regenerate the generated MJCF files in models/",
                     "Check that the generated MJCF files in models/ are current (exit 1 if not), or rewrite them "
                     "with --write.")
    models.add_argument("--write", action="store_true", help="rewrite the files instead of checking them")
    return parser


def _param_option(parser, note: str = "") -> None:
    parser.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                        help="set a controller parameter, validated against the controller's declaration "
                        "(see 'cybership-harness controllers --params NAME'); VALUE is a TOML value (2, 0.5, "
                        f"[2.0, 2.0, 0.5], true) or text; repeat for more{note}")


#: The default of --time-limit in campaign, compare and falsify (harness.campaigns.campaign.default_time_limit).
_CAMPAIGN_LIMIT = "the scenario's time_limit, else 60 s + 10 x its duration"


def _across_versions_option(parser) -> None:
    parser.add_argument("--resume-across-versions", action="store_true",
                        help="with --resume: finish a folder made by other versions of the harness or the controller "
                        "(refused without it), and record that the results mix them")


def _time_limit_option(parser, default: str) -> None:
    parser.add_argument("--time-limit", metavar="S", default=None,
                        help="the most wall-clock time a run may take once its model is built (s): a run still "
                        "going then stops with the fault timeout and keeps what it finished (default: "
                        f"{default})")


def _time_limit(args) -> float | None:
    """--time-limit as seconds (None when not given); anything but a positive finite number is one line of bad
    input."""
    import math

    text = getattr(args, "time_limit", None)
    if text is None:
        return None
    try:
        value = float(text)
    except ValueError:
        value = None
    if value is None or not (math.isfinite(value) and value > 0):
        raise InputError(f"--time-limit: expected a positive number of seconds, got {text!r}")
    return value


def _with_time_limit(spec, args):
    """A campaign with --time-limit for every run, when it is given."""
    import dataclasses

    limit = _time_limit(args)
    return spec if limit is None else dataclasses.replace(spec, time_limit=limit)


def _params(args) -> dict:
    """The --param options as a dict (the last of a key wins), each KEY=VALUE read as TOML."""
    from harness.scenarios.scenario import param_option

    given = [param_option(text) for text in getattr(args, "param", None) or []]
    out = dict(given)
    for key in sorted({k for k, _ in given if [g[0] for g in given].count(k) > 1}):
        print(f"warning: --param {key} given more than once: the last, {key}={out[key]!r}, is used", file=sys.stderr)
    return out


def _version() -> str:
    import importlib.metadata

    try:
        return importlib.metadata.version(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        return "(not installed)"


def _check_steps() -> int:
    from harness.loop.conformance import DEFAULT_STEPS

    return DEFAULT_STEPS


def _check_window() -> int:
    from harness.loop.conformance import DEFAULT_WINDOW

    return DEFAULT_WINDOW


def resolve_scenario(spec: str) -> Path:
    """A path, or the name of a bundled scenario."""
    from harness.resources import bundled_scenarios

    path = Path(spec)
    if path.exists() or path.suffix == ".toml" or "/" in spec:
        return path
    bundled = bundled_scenarios()
    if spec in bundled:
        return bundled[spec]
    import difflib

    close = difflib.get_close_matches(spec, list(bundled), n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise InputError(f"{spec}: no such file, and no bundled scenario of that name{hint}; bundled: {', '.join(bundled)}")


def _output_dir(out: Path | None, name: str, overwrite: bool) -> Path:
    if out is None:
        out = Path("runs") / f"{name}-{time.strftime('%Y%m%d-%H%M%S')}"
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: exists and is not a folder")
    from harness.outputs.run_folder import FILES

    earlier = [f for f in FILES if (out / f).exists()]
    if earlier and not overwrite:
        raise InputError(f"--out {out}: holds an earlier run ({', '.join(earlier)}); pass --overwrite to replace it")
    try:
        out.mkdir(parents=True, exist_ok=True)
        for f in earlier:  # replaced: none of the earlier run's files may stand beside this run's (its recording)
            (out / f).unlink()
    except OSError as exc:
        raise InputError(f"--out {out}: cannot create the folder or replace its files: {exc.strerror}") from None
    return out


def _cmd_run(args) -> int:
    from harness.scenarios import scenario as scenario_mod

    if args.check_steps is not None and args.check_steps < 1:
        raise InputError(f"--check-steps: expected an integer >= 1, got {args.check_steps}")
    if args.check_steps is not None and not args.check_information_structure:
        raise InputError("--check-steps: only with --check-information-structure")
    if args.check_window is not None and args.check_window < 0:
        raise InputError(f"--check-window: expected an integer >= 0, got {args.check_window}")
    if args.check_window is not None and not args.check_information_structure:
        raise InputError("--check-window: only with --check-information-structure")
    scenario = scenario_mod.load(resolve_scenario(args.scenario), vessels=args.vessels, controller=args.controller,
                                 params=_params(args))
    if args.duration is not None:
        scenario = scenario.with_duration(args.duration)
    if args.seed is not None:
        scenario = scenario.with_seed(args.seed)
    limit = _time_limit(args)
    if limit is not None:
        scenario = scenario.with_time_limit(limit)

    from harness.loop.controller import make_controller
    from harness.scenarios import registry

    made = make_controller(scenario)  # before anything is written: a bad controller is bad input
    _check_junit(args.junit, args.out)
    out = _output_dir(args.out, scenario.name, args.overwrite)
    for line in scenario.warnings:  # they do not stop the run; summary.json keeps them too
        print(f"warning: {scenario.source}: {line}", file=sys.stderr)

    from harness.loop import runner
    from harness.outputs.progress import Progress
    from harness.outputs.run_folder import scenario_copy, write_run
    from harness.judge.verdicts import table

    origin = f" ({made.distribution} {made.version})" if made.distribution not in (None, DISTRIBUTION) else ""
    name = made.kind if made.kind != registry.PYTHON else made.factory
    print(f"scenario {scenario.name}: {scenario.fleet.n} vessels, {scenario.duration:g} s, "
          f"controller {name}{origin}, disturbance {scenario.disturbance.kind}")
    recorder = None
    if not args.no_recording or args.spawn:
        from harness.outputs.recording import Recorder

        recorder = Recorder(None if args.no_recording else out / "recording.rrd", spawn=args.spawn, helper=True)
    try:
        steps = None
        if args.check_information_structure:
            steps = args.check_steps if args.check_steps is not None else _check_steps()
        copy = scenario_copy(scenario, args.controller, made.folder)  # the file as it is now, not after the run
        result = runner.execute(scenario, made, recorder=recorder, progress=Progress(scenario.duration),
                                check_information_structure=steps, information_window=args.check_window,
                                loop=args.loop, on_start=lambda: print("running (Ctrl-C stops the run and keeps its "
                                                                       "results)", flush=True))
        written = [str(p) for p in write_run(out, copy, result.summary(), result.trajectory, result.timing,
                                             None if result.error is None else result.error["traceback"],
                                             signals=result.signals)]
    finally:
        if recorder is not None:
            recorder.close()  # the helper process, if the run stopped before it was given the recording
    m = result.metrics
    simulated = result.fault.time if result.fault is not None else scenario.duration
    wall = result.timing["wall_time_s"]
    print(f"simulated {simulated:g} s of {scenario.duration:g} s in {wall:.2f} s wall "
          f"({simulated / wall:.1f}x real time)")
    if m["mujoco_warnings"]:
        print("MuJoCo warnings: " + ", ".join(f"{k} x{v}" for k, v in m["mujoco_warnings"].items()))
    if result.fault is not None:
        f = result.fault
        where = f" (vessels {', '.join(map(str, f.vessels))})" if f.vessels else ""
        print(f"STOPPED at t = {f.time:.3f} s{where}: {f.message}; the files hold the run up to there")
        if result.error is not None:
            _show_traceback(result.error["traceback" if _STATE["debug"] else "user_traceback"],
                            f"the controller's traceback (all of it: {out}/error.txt)")
    refuted = (result.controller.get("open_loop") or {}).get("refuted")
    if refuted:
        print(f"the controller's factory declares an open loop (closes_loop=False), but {refuted['why']}: it is held "
              "to every claim")
    print()
    print(table(result.claimed))
    for name, why in result.not_judged.items():
        print(f"{name}: NOT JUDGED: {why}")
    for name, why in result.not_claimed.items():
        measured = result.verdicts.get(name)
        print(f"{name}: not claimed: {why}" + ("" if measured is None else
                                               f" (measured all the same: {_margin_text(measured)})"))
    print()
    written += [str(out / "recording.rrd")] if (out / "recording.rrd").exists() else []
    if args.junit is not None:
        from harness.outputs import junit

        args.junit.parent.mkdir(parents=True, exist_ok=True)
        junit.write(args.junit, scenario.name, junit.run_cases(scenario.name, result.summary(), wall))
        written.append(str(args.junit))
    status = result.status
    what = (f" ({len(result.not_judged)} claim{'s' if len(result.not_judged) > 1 else ''} not judged: "
            f"{', '.join(result.not_judged)})" if status == "inconclusive" and result.not_judged else
            " (interrupted before the claims were shown)" if status == "inconclusive" and result.fault is not None else
            " (the run makes no claim: nothing it claims was judged)" if status == "inconclusive" else "")
    print(f"{status.upper()}{what}: wrote {', '.join(written)}")
    if not args.no_recording:
        print(f"view the recording with: rerun {out}/recording.rrd")
    return {"passed": EXIT_OK, "failed": EXIT_FAILED, "inconclusive": EXIT_INCONCLUSIVE}[status]


def _cmd_controllers(args) -> int:
    from harness.scenarios.registry import PYTHON, parameters_markdown, registered

    if args.params is not None:  # a registered name, or a factory package.module:callable
        print(parameters_markdown(args.params))
        return EXIT_OK
    rows = registered()
    width = max([len(r["kind"]) for r in rows] + [len(PYTHON)])
    for r in rows:
        origin = f"{r['distribution']} {r['version']}" if r["distribution"] else "(no distribution)"
        print(f"{r['kind']:{width}s}  {r['factory']}  [{origin}]")
    print(f"{PYTHON:{width}s}  any factory named by controller.factory = 'package.module:callable'")
    return EXIT_OK


def _cmd_optimizers(args) -> int:
    from harness.campaigns.optimizers import registered

    rows = registered()
    width = max(len(r["name"]) for r in rows)
    for r in rows:
        origin = f"{r['distribution']} {r['version']}" if r["distribution"] else "(no distribution)"
        print(f"{r['name']:{width}s}  {r['factory']}  [{origin}]" + ("  (the default)" if r["default"] else ""))
    return EXIT_OK


def _cmd_plot(args) -> int:
    from harness.outputs.plots import PlotError, plot_run

    try:
        written = plot_run(args.run_dir)
    except PlotError as exc:
        raise InputError(str(exc)) from None
    for path in written:
        print(f"wrote {path}")
    return EXIT_OK


def _cmd_scenarios(args) -> int:
    from harness.resources import bundled_scenarios
    from harness.scenarios.scenario import ScenarioError, load

    scenarios = bundled_scenarios()
    width = max(map(len, scenarios), default=0)
    for name, path in scenarios.items():
        try:
            s = load(path)
            print(f"{name:{width}s}  {s.fleet.n:4d} vessels  {s.duration:7g} s  {s.description}")
        except ScenarioError as exc:  # a bundled file that does not validate is a bug; show it, keep listing
            print(f"{name:{width}s}  INVALID: {exc.problems[0]}")
        print(f"  {path}")
    print("\nrun one with 'cybership-harness run NAME'; extend one in a file of your own with extends = \"NAME\"")
    return EXIT_OK


def _cmd_fields(args) -> int:
    from harness.scenarios.fields import fields_markdown

    print(fields_markdown())
    return EXIT_OK


#: How signal names are written, and how a formula is: what `signals` ends with.
_SIGNAL_NOTES = (
    "vessels are numbered from 1: x_3 is vessel 3's x, distance_1_2 the centre distance of vessels 1 and 2, "
    "link_length_1_2 the length of the initial link (1, 2)",
    "a formula is STL in RTAMT's syntax, time bounds in s: always (min_distance >= 1.4), "
    "eventually[0:40] (always[0:20] (max_target_distance <= 3.0)); also until, and, or, not, implies",
)


def _cmd_signals(args) -> int:
    from harness.judge.requirements import signal_table

    if args.scenario is None:
        if args.vessels is not None:
            raise InputError("--vessels: only with a SCENARIO")
        rows = [("name", "unit", "family", "meaning"), *signal_table()]
        widths = [max(len(r[k]) for r in rows) for k in range(3)]
        for r in rows:
            print(f"{r[0]:{widths[0]}s}  {r[1]:{widths[1]}s}  {r[2]:{widths[2]}s}  {r[3]}")
        print()
        for line in _SIGNAL_NOTES:
            print(line)
        print("'cybership-harness signals SCENARIO' lists the names a scenario has")
        return EXIT_OK
    from harness.judge.signals import SIGNALS, resolve
    from harness.scenarios.scenario import parse, read_document, signal_facts, with_vessels

    path = resolve_scenario(args.scenario)
    document, source = read_document(path)
    if args.vessels is not None:
        document = with_vessels(document, args.vessels, source)
    scenario = parse(document, source=source, default_name=path.stem, resolve=False)  # the controller not loaded
    fleet = scenario.fleet
    facts = signal_facts(fleet.n, fleet.initial_eta, fleet.communication_radius, scenario.target is not None,
                         fleet.thrust_limits)
    n, links = facts.n, sorted(facts.links)
    rows, missing = [], []
    for s in SIGNALS:
        names, rep = _signal_names(s, n, links)
        if rep is None:  # a pair or link family with no pair or link here
            why = ("needs two vessels or more" if s.family == "pair" else
                   "needs initial links (fleet.communication_radius, and vessels within it at t = 0)")
        else:
            why = resolve(rep, facts)
            why = None if why is None else why.removeprefix(repr(rep)).lstrip(": ")
        if why is None:
            rows.append((names, s.unit, s.meaning))
        else:
            missing.append(f"{s.name} ({why})")
    print(f"signals of {scenario.name}: {n} vessel{'s' if n != 1 else ''}, {len(links)} initial link"
          f"{'s' if len(links) != 1 else ''}, {'a target' if facts.has_target else 'no target'}, "
          f"{'thrust limits' if facts.thrust_limits is not None else 'no thrust limits'}")
    widths = [max(len(r[k]) for r in rows) for k in range(2)]
    for r in rows:
        print(f"{r[0]:{widths[0]}s}  {r[1]:{widths[1]}s}  {r[2]}")
    if links:
        shown = [f"{i + 1}-{j + 1}" for i, j in links]
        print(f"initial links G (within R at t = 0): {', '.join(shown[:24])}"
              + (f", ... ({len(shown)} in all)" if len(shown) > 24 else ""))
    if missing:
        print(f"not in this scenario: {'; '.join(missing)}")
    print()
    for line in _SIGNAL_NOTES:
        print(line)
    return EXIT_OK


def _signal_names(signal, n: int, links: list) -> tuple[str, str | None]:
    """The concrete names of a signal (or family) in a fleet of ``n`` with initial ``links`` (0-based pairs), short
    for a big fleet, and one of them to resolve (None when the family has no name here)."""
    if signal.family in ("fleet", "time"):
        return signal.name, signal.name
    if signal.family == "vessel":
        stem = signal.name.removesuffix("_i")
        names = [f"{stem}_{i}" for i in range(1, min(n, 2) + 1)]
        return (", ".join(names) if n <= 2 else f"{stem}_1 ... {stem}_{n}"), f"{stem}_1"
    stem = signal.name.removesuffix("_i_j")
    if signal.family == "pair":
        if n < 2:
            return "", None
        count = n * (n - 1) // 2
        return (f"{stem}_1_2" if count == 1 else f"{stem}_1_2 ... {stem}_{n - 1}_{n} ({count} pairs)"), f"{stem}_1_2"
    if not links:
        return "", None
    shown = [f"{stem}_{i + 1}_{j + 1}" for i, j in links]
    names = ", ".join(shown) if len(shown) <= 2 else f"{shown[0]} ... {shown[-1]} ({len(shown)} links, below)"
    return names, shown[0]


#: The name of what `judge` writes when --out is not given (then judged-2, judged-3, ...: never overwritten).
JUDGED = "judged"


def _cmd_judge(args) -> int:
    started = time.perf_counter()
    folder = args.folder
    if not folder.exists():
        raise InputError(f"{folder}: no such folder")
    if not folder.is_dir():
        raise InputError(f"{folder}: not a run folder or a campaign folder (a file)")
    if args.out is not None:
        if args.out.exists():
            raise InputError(f"--out {args.out}: exists; judge never overwrites a file (choose another name)")
        if not args.out.parent.is_dir():
            raise InputError(f"--out {args.out}: no such folder: {args.out.parent}")
    campaign = (any((folder / n).is_file() for n in ("campaign.json", "comparison.json", "results.parquet"))
                or ((folder / "runs").is_dir() and not (folder / "scenario.toml").is_file()))
    return _judge_campaign(args, started) if campaign else _judge_run(args, started)


def _read_run(folder: Path, signals: bool = True):
    """A run folder read back for ``judge``: the Run, its scenario as data (the controller's code is not loaded) and,
    with ``signals``, its base signals (``signals.npz``: :class:`harness.judge.signals.Base`)."""
    import zipfile

    from harness.judge.signals import Base
    from harness.outputs.results import ResultsError, load_run
    from harness.scenarios.scenario import parse, signal_facts

    try:
        run = load_run(folder)
    except ResultsError as exc:
        raise InputError(str(exc)) from None
    path = folder / "signals.npz"
    if not path.is_file():
        raise InputError(f"{folder}: no signals.npz (the signals requirements are judged on, at every control step): "
                         "this run did not keep them, it cannot be judged again")
    scenario = parse(run.scenario, source=str(folder / "scenario.toml"), resolve=False)
    if not signals:
        return run, scenario, None
    try:
        base = Base.load(path)
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise InputError(f"{path}: cannot read it: {type(exc).__name__}: {exc}") from None
    fleet = scenario.fleet
    facts = signal_facts(fleet.n, fleet.initial_eta, fleet.communication_radius, scenario.target is not None,
                         fleet.thrust_limits)
    shapes = base.eta.ndim == 3 and all(a.shape == base.eta.shape for a in (base.nu, base.tau)) \
        and base.eta.shape[0] == len(base.t)
    if base.facts != facts or not shapes:
        raise InputError(f"{path}: does not match {folder / 'scenario.toml'} (its fleet, initial links, target or "
                         "thrust limits differ, or its arrays' shapes): not this run's signals")
    return run, scenario, base


def _refuse_guides_as_objective(spec, objective) -> None:
    """A guide (marked ``guide = true``, as a campaign's guides are) or a requirement on what the controller reports
    about itself cannot be what a search or an estimate counts as failure: one line, exit 2."""
    from harness.judge.requirements import Requirement, reads_report

    for r in spec.document.get("requirements") or []:  # checked by the campaign's load: a name and a formula
        if r["name"] not in objective:
            continue
        said = reads_report(Requirement(r["name"], r["formula"]))
        if said:
            raise InputError(f"--objective: {r['name']!r} reads {', '.join(said)}, what the controller reports about "
                             "itself: it can guide a search (--guide), never decide what fails")
        if r.get("guide"):
            raise InputError(f"--objective: {r['name']!r} is a guide (guide = true, or the campaign's guides): it "
                             "warns of a failure, it decides none")


def _margin_text(verdict) -> str:
    """A verdict's margin and its unit (none for a ratio): ``+0.514 m``, ``-264.876``."""
    return f"{verdict.margin:+.3f}" + (f" {verdict.unit}" if verdict.unit else "")


def _requirements_file(path: Path) -> tuple:
    """The requirements of a ``--requirements`` file: ``[[requirements]]`` tables and nothing else, read by the
    scenario's own schema (one line per problem, with its key path)."""
    from harness.judge.requirements import Requirement
    from harness.scenarios.fields import FIELDS
    from harness.scenarios.scenario import ScenarioError, _read_toml
    from harness.scenarios.schema import read

    document, source = _read_toml(path)
    values = read(document, tuple(f for f in FIELDS if f.key == "requirements"), (), (), source)
    if not values["requirements"]:
        raise ScenarioError(["requirements: missing: the file holds [[requirements]] tables (name, formula, "
                             "description) and nothing else"], source)
    return tuple(Requirement(r["name"], r["formula"], r["description"], guide=r.get("guide", False))
                 for r in values["requirements"])


def _check_requirements(requirements, scenario, source: str, where: str = "") -> None:
    """Every requirement can be judged on ``scenario`` (its signals, its duration): else one line each, as the
    scenario's own ``[[requirements]]`` are checked (``requirements[i].formula: ...``)."""
    from harness.scenarios.scenario import ScenarioError, _requirement_problems

    fleet = scenario.fleet
    problems = _requirement_problems(requirements, fleet.initial_eta, fleet.communication_radius,
                                     scenario.target is not None, fleet.thrust_limits,
                                     scenario.physics.control_period, scenario.duration)
    if problems:
        raise ScenarioError([p + where for p in problems], source)


def _judged(scenario, base, requirements) -> tuple[dict, dict, str, set]:
    """The verdicts, the requirements not judged (with why), the status and the guides (judged and shown, never
    claimed: they decide no status): the runner's own code path."""
    from harness.judge.requirements import RequirementError, judge_requirements

    try:
        verdicts, not_judged = judge_requirements(scenario, base, requirements)
    except RequirementError as exc:  # checked before; a mismatch of the folder's files would say it here
        raise InputError(f"{scenario.source}: {exc}") from None
    from harness.judge.requirements import is_guide

    guides = {r.name for r in requirements if is_guide(r)}  # marked so, or on the controller's own report
    status = ("failed" if any(not v.passed for k, v in verdicts.items() if k not in guides) else
              "inconclusive" if set(not_judged) - guides or len(guides) == len(requirements) else "passed")
    return verdicts, not_judged, status, guides


def _free_name(folder: Path, suffix: str) -> Path:
    """``judged.json`` in ``folder``, or ``judged-2.json``, ``judged-3.json``, ... : the first that is not there."""
    path, k = folder / f"{JUDGED}{suffix}", 2
    while path.exists():
        path, k = folder / f"{JUDGED}-{k}{suffix}", k + 1
    return path


_STATUS_EXIT = {"passed": EXIT_OK, "failed": EXIT_FAILED, "inconclusive": EXIT_INCONCLUSIVE}


def _judge_run(args, started: float) -> int:
    from harness.files import write_json_atomic
    from harness.judge.verdicts import table

    folder = args.folder
    run, scenario, base = _read_run(folder)
    if args.requirements is not None:
        requirements = _requirements_file(args.requirements)
        _check_requirements(requirements, scenario, str(args.requirements))
        origin = str(args.requirements)
    else:
        requirements = scenario.requirements
        origin = f"{folder / 'scenario.toml'} (the run's own)"
        if not requirements:
            raise InputError(f"{folder}: the run has no [[requirements]] to judge again; give --requirements FILE")
    steps, end = len(base.t), (float(base.t[-1]) if len(base.t) else 0.0)
    print(f"judge {folder}: {len(requirements)} requirement{'s' if len(requirements) != 1 else ''} of {origin} on "
          f"its signals.npz ({steps} control steps, t = 0 to {end:g} s), without simulating")
    fault = run.summary.get("fault")
    if fault:
        print(f"note: the run stopped on the fault {fault.get('kind')} at t = {fault.get('time')} s: its signals end "
              "there")
    c0 = time.perf_counter()
    verdicts, not_judged, status, guides = _judged(scenario, base, requirements)
    judging = time.perf_counter() - c0  # RTAMT's monitoring and the signals' derivation, the rest is reading files
    from harness.judge.claims import guide_why
    out = args.out if args.out is not None else _free_name(folder, ".json")
    wall = time.perf_counter() - started
    document = {
        "run": str(folder), "run_absolute": str(folder.resolve()), "scenario": scenario.name,
        "requirements_file": None if args.requirements is None else str(args.requirements),
        "requirements": [{"name": r.name, "formula": r.formula, "description": r.description,
                          **({"guide": True} if r.name in guides else {})} for r in requirements],
        "status": status, "passed": status == "passed",
        "verdicts": {name: v.as_dict() for name, v in verdicts.items() if name not in guides},
        "not_judged": {name: why for name, why in not_judged.items() if name not in guides},
        "not_claimed": {name: {"why": guide_why(r), "measured": None if r.name not in verdicts else
                               verdicts[r.name].as_dict(), "guide": True,
                               **({"not_judged": not_judged[r.name]} if r.name in not_judged else {})}
                        for r in requirements if (name := r.name) in guides},
        "signals": {"file": "signals.npz", "steps": steps, "end_s": end}, "wall_time_s": round(wall, 4),
        "judging_time_s": round(judging, 4),
    }
    try:
        write_json_atomic(out, document)
    except OSError as exc:
        raise InputError(f"{out}: cannot write it: {exc.strerror}") from None
    print()
    print(table({k: v for k, v in verdicts.items() if k not in guides}))
    for name, why in not_judged.items():
        print(f"{name}: {'not judged' if name in guides else 'NOT JUDGED'}: {why}")
    for r in requirements:
        if r.name in guides and r.name in verdicts:
            print(f"{r.name}: not claimed: {guide_why(r)} (measured all the same: {_margin_text(verdicts[r.name])})")
    print()
    took = (run.timing or {}).get("wall_time_s")
    print(f"judged in {wall:.3f} s wall ({judging:.3f} s of it judging), without simulating"
          + ("" if took is None else f"; the run took {took:g} s"))
    unjudged = [k for k in not_judged if k not in guides]
    what = ("" if status != "inconclusive" else f" ({len(unjudged)} not judged: {', '.join(unjudged)})" if unjudged
            else " (every requirement is a guide: no claim to judge)")
    print(f"{status.upper()}{what}: wrote {out}")
    return _STATUS_EXIT[status]


def _judge_campaign(args, started: float) -> int:
    from harness.campaigns.engine import varied_columns, write_table

    folder = args.folder
    if args.requirements is None:
        raise InputError(f"{folder}: a campaign folder: give --requirements FILE (its runs' own verdicts are in "
                         "results.parquet)")
    runs = folder / "runs"
    ids = sorted(p.name for p in runs.iterdir() if p.is_dir()) if runs.is_dir() else []
    if not ids:
        raise InputError(f"{folder}: no run folders in {runs}")
    kept = [i for i in ids if (runs / i / "signals.npz").is_file()]
    lacking = [i for i in ids if i not in kept]
    if not kept:
        raise InputError(f"{folder}: none of its {len(ids)} runs kept signals.npz: nothing to judge again")
    requirements = _requirements_file(args.requirements)
    for run_id in kept:  # the file against every run's scenario before anything is judged: bad input is refused whole
        _, scenario, _ = _read_run(runs / run_id, signals=False)
        _check_requirements(requirements, scenario, str(args.requirements), f" (in run {run_id})")
    given = {}  # results.parquet's rows: each run's index, controller and varied values
    if (folder / "results.parquet").is_file():
        import pyarrow.parquet as pq

        try:
            table = pq.read_table(folder / "results.parquet").to_pylist()
        except (OSError, ValueError) as exc:
            raise InputError(f"{folder / 'results.parquet'}: cannot read it: {type(exc).__name__}: {exc}") from None
        columns = ["index", "controller", *varied_columns(table)]
        given = {r.get("run_id"): {c: r[c] for c in columns if c in r} for r in table}
    print(f"judge {folder}: {len(requirements)} requirement{'s' if len(requirements) != 1 else ''} of "
          f"{args.requirements} on {len(kept)} of its {len(ids)} runs, without simulating", flush=True)
    if lacking:
        shown = ", ".join(lacking[:10]) + (f", ... ({len(lacking)} in all)" if len(lacking) > 10 else "")
        print(f"{len(lacking)} run{'s' if len(lacking) != 1 else ''} kept no signals.npz, not judged: {shown}")
    rows, units, statuses, guides = [], {}, [], set()
    for run_id in kept:
        _, scenario, base = _read_run(runs / run_id)
        verdicts, not_judged, status, guides = _judged(scenario, base, requirements)
        statuses.append(status)
        row = {"run_id": run_id, **given.get(run_id, {}), "status": status, "passed": status == "passed"}
        for req in requirements:
            v = verdicts.get(req.name)
            row[f"{req.name}.passed"] = None if v is None else v.passed
            row[f"{req.name}.margin"] = None if v is None else v.margin
            if req.name in guides:
                row[f"{req.name}.guide"] = True  # judged and shown, never claimed
            if v is not None:
                units.setdefault(req.name, v.unit)
        row["not_judged"] = "; ".join(f"{k}: {why}" for k, why in not_judged.items()) or None
        rows.append(row)
    out = args.out if args.out is not None else _free_name(folder, ".parquet")
    try:
        write_table(out, rows)
    except OSError as exc:
        raise InputError(f"{out}: cannot write it: {exc.strerror}") from None
    for req in requirements:
        judged = [r for r in rows if r[f"{req.name}.passed"] is not None]
        if not judged:
            print(f"{req.name}: not judged in any run")
            continue
        margins = sorted((r[f"{req.name}.margin"], r["run_id"]) for r in judged)
        import statistics

        median = statistics.median(m for m, _ in margins)
        passed = sum(bool(r[f"{req.name}.passed"]) for r in judged)
        unit = units.get(req.name, "")
        label = f"{req.name} (a guide, not claimed)" if req.name in guides else req.name
        print(f"{label}: {passed}/{len(judged)} passed; margin min {margins[0][0]:+.3f} {unit} (run "
              f"{margins[0][1]}), median {median:+.3f} {unit}"
              + (f"; not judged in {len(rows) - len(judged)}" if len(judged) < len(rows) else ""))
    wall = time.perf_counter() - started
    print(f"judged {len(rows)} runs in {wall:.3f} s wall, without simulating")
    status = ("failed" if "failed" in statuses else
              "inconclusive" if "inconclusive" in statuses or lacking else "passed")
    what = ("" if status != "inconclusive" else " (every requirement is a guide: no claim to judge)"
            if len(guides) == len(requirements) else " (some runs not judged)")
    print(f"{status.upper()}{what}: wrote {out}")
    return _STATUS_EXIT[status]


def _cmd_models(args) -> int:
    from harness.truth.fleet import generated_models, write_models
    from harness.resources import models_dir

    if args.write:
        written = write_models()
        print(f"wrote {', '.join(written)}" if written else "models are up to date")
        return EXIT_OK
    stale = [n for n, text in generated_models().items() if not (models_dir() / n).exists() or (models_dir() / n).read_text() != text]
    if stale:
        print(f"out of date: {', '.join(stale)} (run 'cybership-harness models --write')")
        return EXIT_FAILED
    print("models are up to date")
    return EXIT_OK


def _cmd_convergence(args) -> int:
    from harness.campaigns import convergence
    from harness.scenarios import scenario as scenario_mod

    reference = convergence.REFERENCE if args.reference is None else args.reference
    tolerance = convergence.TOLERANCE if args.tolerance is None else args.tolerance
    for flag, value in (("--reference", reference), ("--tolerance", tolerance), *(("--timesteps", h) for h in
                                                                                  args.timesteps or ())):
        if not (value > 0 and value < float("inf")):
            raise InputError(f"{flag}: expected a positive number, got {value!r}")
    scenario = scenario_mod.load(resolve_scenario(args.scenario), vessels=args.vessels)
    if args.duration is not None:
        scenario = scenario.with_duration(args.duration)
    print(f"scenario {scenario.name}: {scenario.duration:g} s, control period {scenario.physics.control_period:g} s, "
          f"bundled timestep {scenario.physics.timestep:g} s; reference {reference:g} s, tolerance {tolerance:g}",
          flush=True)
    _, ref_fault, rows = convergence.study(scenario, args.timesteps, reference=reference, tolerance=tolerance,
                                           progress=lambda line: print(line, flush=True))
    if ref_fault is not None:
        print(f"note: the reference run stopped on a fault ({ref_fault})")
    print(convergence.table(rows, tolerance))
    good = [r.timestep for r in rows if r.converged(tolerance)]
    print(f"coarsest converged timestep: {max(good):g} s" if good else "no candidate converged")
    return EXIT_OK


def _check_junit(path: Path | None, out: Path | None) -> None:
    """--junit FILE must be writable where it is: in an existing folder, or in the --out folder (made by the
    command)."""
    if path is None:
        return
    if path.is_dir():
        raise InputError(f"--junit {path}: is a folder; expected a file name")
    parent = path.parent.resolve()
    made = out is not None and (parent == out.resolve() or out.resolve() in parent.parents)
    if not parent.is_dir() and not made:
        raise InputError(f"--junit {path}: no such folder: {path.parent}")


def _cluster_args(args) -> None:
    """--workers and --scheduler (campaign, compare, falsify), and an --out that is not a file."""
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers: expected an integer >= 1, got {args.workers}")
    if args.workers is not None and args.scheduler is not None:
        raise InputError("--workers: not with --scheduler (the cluster has its own workers)")
    if args.out.exists() and not args.out.is_dir():
        raise InputError(f"--out {args.out}: exists and is not a folder")


def _make_out(out: Path) -> None:
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--out {out}: cannot create the folder: {exc.strerror}") from None


def _check_controllers(spec, controllers=(None,)):
    """Each controller (the campaign scenario's own for None) can be made, before anything runs: a bad factory is
    bad input (one line, exit 2), not a campaign of failed runs. Returns the first sample's scenario (None when it
    is refused)."""
    import tomllib

    from harness.campaigns.campaign import iter_samples, make_run
    from harness.loop.controller import make_controller
    from harness.scenarios.scenario import parse

    from harness.scenarios import registry

    table = spec.document.get("controller")
    if None in controllers and isinstance(table, dict):  # the scenario's own: found (imported) here, or bad input
        registry.find_in(table, str(spec.scenario))
    row = next(iter_samples(spec), {}) if spec.runs else {}
    first = None
    for controller in controllers:
        run = make_run(spec, 0, row, controller)
        if run.refused is None:
            first = parse(tomllib.loads(run.text), source=str(spec.scenario))
            make_controller(first)
    return first


def _check_params(spec, controllers=(None,)) -> None:
    """--param against each controller's declaration (the campaign scenario's own for None), before anything runs."""
    from harness.scenarios.scenario import check_params, with_controller

    for controller in controllers:
        document = spec.document if controller is None else with_controller(spec.document, controller,
                                                                            str(spec.scenario))[0]
        check_params(document, spec.params, str(spec.scenario))


def _campaign_args(args) -> None:
    _cluster_args(args)
    if getattr(args, "resume_across_versions", False) and not args.resume:
        raise InputError("--resume-across-versions: only with --resume")
    _check_junit(args.junit, args.out)
    out = args.out
    if (out / "results.parquet").exists() and not args.resume:
        raise InputError(f"--out {out}: holds an earlier campaign; pass --resume to finish it")


def _run_campaign(args, spec, controllers=None, decide=None) -> dict:
    from harness.campaigns import engine
    from harness.outputs.progress import CampaignProgress
    from harness.loop.runner import sigint_flag

    _make_out(args.out)
    try:
        with sigint_flag() as interrupted:
            return engine.execute(spec, args.out, workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                                  record=args.record, controllers=controllers, progress=CampaignProgress,
                                  interrupted=interrupted, decide=decide,
                                  across_versions=args.resume_across_versions)
    except (engine.ResumeMismatch, engine.ConnectError) as exc:
        raise InputError(str(exc)) from None


#: How each status reads in the campaign's first line (the counts of campaign.json's ``counts``).
_STATUS_WORDS = {"passed": "passed", "failed": "failed", "fault": "fault (the controller's: counted as failed)",
                 "inconclusive": "inconclusive (a claim not judged, or none made: in no rate)",
                 "harness_error": "harness error (the harness's own: in no rate)",
                 "worker_lost": "worker lost (in no rate)", "refused": "refused by the scenario rules"}


def _print_statistics(stats: dict, indent: str = "") -> None:
    counts = stats["counts"]
    said = [f"{counts[s]} {w}" for s, w in _STATUS_WORDS.items() if counts.get(s) or s in ("passed", "failed")]
    kinds = counts.get("faults") or {}
    done = sum(v for k, v in counts.items() if k != "faults")
    size = str(stats["runs"]) if done == stats["runs"] else f"{done} of {stats['runs']}"
    print(f"{indent}{size} runs: " + ", ".join(said)
          + (f" [{', '.join(f'{k} {n}' for k, n in kinds.items())}]" if kinds else ""))
    for name, v in [*stats["verdicts"].items(), *((stats.get("guides") or {}).items())]:
        unit = v.get("unit") or _UNITS.get(name, "")
        margin = v.get("margin")
        label = f"{name} (a guide, not claimed)" if name in (stats.get("guides") or {}) else name
        print(f"{indent}{label}: {v['passed']}/{v['of']} passed ({100 * v['rate']:.1f} %, 95 % CI "
              f"{100 * v['ci95'][0]:.1f}-{100 * v['ci95'][1]:.1f} %)"
              + (f"; margin min {margin['min']:+.3f} {unit}, median {margin['median']:+.3f} {unit}" if margin else ""))
    raised = stats.get("raised") or {}
    if raised.get("runs"):  # the controller's (or its factory's) own exception: the user's bug, not a verdict
        first = raised["first"][0]
        print(f"{indent}the controller raised in {raised['runs']} run{'s' if raised['runs'] > 1 else ''}, the first: "
              f"{first['error']} (its traceback: runs/{first['run_id']}/error.txt)")
    overall = stats.get("overall")
    if overall:
        print(f"{indent}every claim held in {overall['passed']}/{overall['of']} runs ({100 * overall['rate']:.1f} %, "
              f"95 % CI {100 * overall['ci95'][0]:.1f}-{100 * overall['ci95'][1]:.1f} %); worst runs: "
              f"{', '.join(overall['worst_runs']) or '-'}")


#: The unit of each verdict's margin, for a campaign's statistics that do not carry it.
_UNITS = {"no_collision": "m", "connectivity": "m", "region_tracking": "m", "bounded": "Np",
          "information_structure": "checks"}


def _all_passed(stats: dict) -> bool:
    """Every sample accounted for, at least one run judged, and every judged run passed (refused samples aside)."""
    overall = stats.get("overall")
    finished = _accounted(stats)
    return bool(finished and overall and overall["of"] and overall["passed"] == overall["of"])


def _accounted(stats: dict) -> bool:
    """Every sample has its row, and none was lost or met the harness's own error (not an interrupted campaign)."""
    counts = stats["counts"]
    return (sum(counts[s] for s in ("passed", "failed", "fault", "inconclusive", "refused")) == stats["runs"])


def _campaign_exit(stats_list: list[dict]) -> int:
    """1 when a judged run of any statistics failed or faulted (a failure found); else 0 when every sample of every
    statistics is accounted for, some run was judged and none was inconclusive; else 3 (no answer: inconclusive
    runs, lost runs or the harness's errors, an interruption, or nothing judged)."""
    if any(s["counts"]["failed"] or s["counts"]["fault"] for s in stats_list):
        return EXIT_FAILED
    if all(_all_passed(s) and not s["counts"]["inconclusive"] for s in stats_list):
        return EXIT_OK
    return EXIT_INCONCLUSIVE


def _wrote(out: Path, names) -> str:
    return ", ".join(f"{out}/{n}" for n in names if (out / n).exists())


def _campaign_junit(path: Path | None, out: Path, suite: str) -> None:
    """The JUnit XML of a campaign's table (every run's verdicts from its runs/<id>/summary.json)."""
    if path is None:
        return
    import pyarrow.parquet as pq

    from harness.campaigns import engine
    from harness.outputs import junit
    from harness.outputs.results import ResultsError, load_run

    cases = []
    for row in pq.read_table(out / "results.parquet").to_pylist():
        summary = None
        if engine.has_folder(row):  # a run that reported, a fault among them (a timeout has its folder too)
            try:
                summary = load_run(out / "runs" / row["run_id"]).summary
            except ResultsError:  # a run whose folder is gone: its row says what it can
                pass
        who = f"{row['controller']}." if row.get("controller") else ""
        cases += junit.row_cases(f"{suite}.{who}run-{row['index']}-{row['run_id']}", row, summary)
    junit.write(path, suite, cases)
    print(f"wrote {path}")


def _cmd_campaign(args) -> int:
    from harness.campaigns import campaign as campaign_mod

    decide = _decision(args)
    _campaign_args(args)
    spec = _with_time_limit(campaign_mod.load(args.file, params=_params(args)), args)
    if decide is not None and spec.sampler in ("grid", "saltelli"):
        raise InputError(f"--decide: a {spec.sampler} campaign's runs in order are no random sample (a grid's last "
                         f"axis runs fastest, Saltelli's design comes in blocks); decide on a monte_carlo or sobol "
                         f"campaign")
    _check_params(spec)
    first = _check_controllers(spec)
    print(f"campaign {spec.name}: {spec.runs} runs of {spec.scenario.name} ({spec.sampler}, seed {spec.seed})"
          + _estimate(spec, first, args.workers), flush=True)
    if decide is not None:
        print(f"deciding pass_rate >= {decide.theta:g} (indifference {decide.indifference:g}, alpha {decide.alpha:g}, "
              f"beta {decide.beta:g}): the runs in the campaign's order, stopping once it is decided", flush=True)
    stats = _run_campaign(args, spec, decide=decide)
    _print_statistics(stats)
    print(f"wrote {_wrote(args.out, ('results.parquet', 'campaign.json', 'fig_margins.png', 'sensitivity.json', 'fig_sensitivity.png'))}")
    if (args.out / "sensitivity.json").exists():
        _print_sensitivity(args.out / "sensitivity.json")
    _campaign_junit(args.junit, args.out, spec.name)
    if decide is not None:
        d = stats["decision"]
        if d["decision"] is None:  # interrupted before the question was decided
            print(f"decision: none: interrupted after {d['runs']} judged runs ({d['passes']} passed); --resume goes "
                  f"on from there")
            return EXIT_INCONCLUSIVE
        print(f"decision: pass_rate >= {d['theta']:g} {d['decision']} after {d['runs']} judged runs "
              f"({d['passes']} passed; {d['samples_used']} of {spec.runs} samples in order), at alpha {d['alpha']:g}, "
              f"beta {d['beta']:g}, indifference {d['indifference']:g} (the rates above are of the runs to the "
              f"decision, biased toward it: the decision's error rates are what it states)")
        return {"holds": EXIT_OK, "does not hold": EXIT_FAILED}.get(d["decision"], EXIT_INCONCLUSIVE)
    return _campaign_exit([stats])


def _print_sensitivity(path: Path) -> None:
    """Each margin's three strongest axes by their total Sobol' index, from sensitivity.json."""
    import json

    result = json.loads(path.read_text())
    for name, output in result["outputs"].items():
        if "skipped" in output:
            print(f"sensitivity of {name}: not computed ({output['skipped']})")
            continue
        top = output["ranking"][:3]
        print(f"sensitivity of {name} (total Sobol' index ST, 95 % interval): " + "; ".join(
            f"{a} {output['indices'][a]['ST']:.2f} [{output['indices'][a]['ST_ci'][0]:.2f}, "
            f"{output['indices'][a]['ST_ci'][1]:.2f}]" for a in top))


def _decision(args):
    """The sequential decision of --decide (checked before anything runs), or None."""
    from harness.campaigns.inference import SequentialDecision, parse_decide

    given = [o for o, default in (("alpha", 0.05), ("beta", 0.05), ("indifference", 0.05))
             if getattr(args, o) != default]
    if args.decide is None:
        if given:
            raise InputError(f"--{given[0]}: only with --decide")
        return None
    try:
        theta = parse_decide(args.decide)
    except ValueError as exc:
        raise InputError(f"--decide: {exc}") from None
    try:
        return SequentialDecision(theta, args.alpha, args.beta, args.indifference)
    except ValueError as exc:
        raise InputError(f"--decide: {exc}") from None


def _estimate(spec, first, workers) -> str:
    """``; about 4 min on 2 workers``: a campaign's estimated wall time, before it starts (from the first run's
    fleet size and duration, at :data:`harness.campaigns.campaign.VESSEL_SECONDS_PER_SECOND`)."""
    from harness.campaigns.campaign import estimated_seconds
    from harness.outputs.progress import _duration

    if first is None:
        return ""
    workers = workers or os.cpu_count() or 1
    seconds = estimated_seconds(spec.runs, first.duration, first.fleet.n, workers)
    return f"; about {_duration(seconds)} on {workers} worker{'s' if workers > 1 else ''}"


def _cmd_compare(args) -> int:
    from harness.campaigns import campaign as campaign_mod
    from harness.scenarios.scenario import with_controller

    _campaign_args(args)
    controllers = list(dict.fromkeys(args.controller))
    if len(controllers) < 2:
        raise InputError("--controller: give two or more different controllers to compare")
    spec = _with_time_limit(campaign_mod.load(args.file, params=_params(args)), args)
    for c in controllers:  # a bad name is bad input, before anything runs
        with_controller(spec.document, c, str(spec.scenario))
    _check_params(spec, controllers)
    _check_controllers(spec, controllers)
    print(f"compare {', '.join(controllers)} on campaign {spec.name}: {spec.runs} samples of {spec.scenario.name} "
          f"each ({spec.sampler}, seed {spec.seed})", flush=True)
    result = _run_campaign(args, spec, controllers)
    for c in controllers:
        print(f"{c}:")
        _print_statistics(result["statistics"][c], "  ")
    for p in result["paired"]:
        print(f"paired over the {p['samples']} samples judged in both ({p['excluded']} excluded): {p['a']} passed and "
              f"{p['b']} failed in {p['a_passed_b_failed']}; {p['b']} passed and {p['a']} failed in "
              f"{p['b_passed_a_failed']}; both passed {p['both_passed']}, both failed {p['both_failed']}")
        if p["samples"]:
            print(f"  pass rate {p['a']} - {p['b']}: {100 * p['difference']:+.1f} points, 95 % CI "
                  f"{100 * p['ci95'][0]:+.1f} to {100 * p['ci95'][1]:+.1f} (paired: Newcombe's hybrid score "
                  f"interval); exact McNemar test on the {p['a_passed_b_failed'] + p['b_passed_a_failed']} "
                  f"discordant pairs: p = {p['mcnemar_p']:.3g}")
    print(f"wrote {_wrote(args.out, ('results.parquet', 'comparison.json', 'fig_margins.png'))}")
    _campaign_junit(args.junit, args.out, spec.name)
    return _campaign_exit([result["statistics"][c] for c in controllers])


def _cmd_estimate(args) -> int:
    from harness.campaigns import campaign as campaign_mod
    from harness.campaigns import estimation
    from harness.campaigns import falsify
    from harness.campaigns.engine import ConnectError

    _cluster_args(args)
    for option, value, ok in (("--budget", args.budget, args.budget >= 1),
                              ("--target-cov", args.target_cov, args.target_cov > 0),
                              ("--level-size", args.level_size, args.level_size >= 1),
                              ("--seed", args.seed, 0 <= args.seed < 2 ** 32)):
        if not ok:
            raise InputError(f"{option}: out of range, got {value}")
    if args.method != "monte_carlo" and args.level_size > args.budget:
        raise InputError(f"--budget: {args.budget} simulations do not hold one level of {args.level_size} "
                         f"(--level-size): raise the budget or lower the level size")
    out = args.out
    earlier = [f for f in ("estimate.json", "evaluations.parquet") if (out / f).exists()]
    if earlier:
        raise InputError(f"--out {out}: holds an earlier estimate ({', '.join(earlier)}); choose another folder")
    spec = _with_time_limit(campaign_mod.load(args.file, search=True, params=_params(args)), args)
    written = [r.get("name") for r in spec.document.get("requirements") or [] if isinstance(r, dict)]
    if args.objective not in falsify.OBJECTIVES + tuple(written):
        raise InputError(f"--objective: expected one of {', '.join(falsify.OBJECTIVES + tuple(written))}, got "
                         f"{args.objective!r}")
    _refuse_guides_as_objective(spec, (args.objective,))
    try:
        laws = campaign_mod.marginals(spec)
    except ValueError as exc:
        raise InputError(f"{args.file}: {exc}") from None
    if not laws:
        raise InputError(f"{args.file}: vary: the estimate needs at least one continuous [[vary]] axis")
    _check_params(spec)
    _check_controllers(spec)
    _make_out(out)
    random = len(campaign_mod.free_dimensions(spec))
    held = len(laws) - random
    print(f"estimate {spec.name}: P({args.objective} margin <= 0) over {random} random dimensions"
          + (f" ({held} of zero width held)" if held else "") + f" of "
          f"{spec.scenario.name} by {args.method}, at most {args.budget} simulations, target coefficient of "
          f"variation {args.target_cov:g}", flush=True)
    try:
        report = estimation.execute(spec, out, method=args.method, budget=args.budget, target_cov=args.target_cov,
                                    objective=args.objective, seed=args.seed, level_size=args.level_size,
                                    workers=args.workers, scheduler=args.scheduler,
                                    progress=lambda line: print(line, file=sys.stderr, flush=True))
    except ConnectError as exc:
        raise InputError(str(exc)) from None
    except ValueError as exc:  # the estimator's own (a budget that holds no level)
        raise InputError(f"estimate: {exc}") from None
    except estimation.EstimateError as exc:
        print(f"error: the estimate stopped: {exc}; the evaluations so far: {out}/evaluations.parquet",
              file=sys.stderr)
        return EXIT_INCONCLUSIVE
    cov = report["coefficient_of_variation"]
    print(f"P(fail) = {report['probability']:.4g}, 95 % CI {report['ci95'][0]:.4g}-{report['ci95'][1]:.4g}, "
          f"coefficient of variation {'-' if cov is None else f'{cov:.3f}'}, from {report['evaluations']} "
          f"simulations ({report['stopped']}; {report['counts']['fault']} faults, {report['counts']['refused']} "
          f"refused counted as passing)"
          + (f"; plain Monte Carlo would need about {report['monte_carlo_equivalent']:,} for that coefficient"
             if report.get("monte_carlo_equivalent") else ""))
    if not report.get("converged", True):
        print("note: the budget ran out before the method reached the failure region: the estimate is plain Monte "
              "Carlo on its first level")
    print(f"wrote {out}/estimate.json, {out}/evaluations.parquet")
    return EXIT_OK


def _cmd_falsify(args) -> int:
    from harness.campaigns import campaign as campaign_mod
    from harness.campaigns import falsify
    from harness.loop.runner import sigint_flag

    _cluster_args(args)
    budget = falsify.DEFAULT_BUDGET if args.budget is None else args.budget
    if budget < 1:
        raise InputError(f"--budget: expected an integer >= 1, got {budget}")
    if args.seed < 0:
        raise InputError(f"--seed: expected an integer >= 0, got {args.seed}")
    out = args.out
    earlier = [f for f in ("falsification.json", "evaluations.parquet", "counterexample.toml") if (out / f).exists()]
    if earlier:
        raise InputError(f"--out {out}: holds an earlier falsification ({', '.join(earlier)}); choose another folder")
    spec = _with_time_limit(campaign_mod.load(args.file, search=True, params=_params(args)), args)
    from harness.scenarios.schema import suggest

    written = [r.get("name") for r in spec.document.get("requirements") or [] if isinstance(r, dict)]
    objective = falsify.members(args.objective)
    for name in objective or ("",):  # each a claim, or a requirement the runs are judged on
        if name not in falsify.OBJECTIVES + tuple(written):
            raise InputError(f"--objective: expected one of {', '.join(falsify.OBJECTIVES + tuple(written))} (or "
                             f"several, separated by commas), got {name!r}{suggest(name, list(written))}")
    guides = spec.guides if args.guide is None else falsify.members(args.guide)
    if args.guide is not None:  # the runs judge --guide's requirements as guides, and the file's others as claims
        spec = campaign_mod.with_guides(spec, [g for g in guides if g in written])
    for name in guides:
        if name not in written:
            raise InputError(f"--guide: {name!r} is not a requirement of the campaign or its scenario"
                             f"{suggest(name, written)}" + (f" ({', '.join(written)})" if written else ""))
        if name in objective:
            where = "--guide" if args.guide is not None else f"{args.file}: guides"
            raise InputError(f"{where}: {name!r} is in --objective too; a guide warns, the objective falsifies")
    _refuse_guides_as_objective(spec, objective)
    from harness.campaigns.optimizers import OptimizerError, names as optimizer_names

    tolerance = falsify.SHRINK_TOLERANCE if args.shrink_tolerance is None else args.shrink_tolerance
    if not 0 < tolerance < 0.5:
        raise InputError(f"--shrink-tolerance: expected a fraction of each axis's range in (0, 0.5), got {tolerance}")

    if args.optimizer not in optimizer_names():
        raise InputError(f"--optimizer: no optimizer named {args.optimizer!r} is registered"
                         f"{suggest(args.optimizer, list(optimizer_names()))}; registered: "
                         f"{', '.join(optimizer_names())} (cybership-harness optimizers)")
    falsify.check(spec)
    _check_params(spec)
    _check_controllers(spec)
    from harness.campaigns.campaign import dimensions, free_dimensions
    from harness.campaigns.optimizers import make as make_optimizer

    try:  # an optimiser whose factory fails is refused before anything is written
        make_optimizer(args.optimizer, len(free_dimensions(spec)), seed=args.seed, budget=budget)
    except OptimizerError as exc:
        raise InputError(str(exc)) from None
    _make_out(out)

    dims, free = dimensions(spec), len(free_dimensions(spec))
    print(f"falsify {spec.name}: {args.optimizer} over {free} dimensions of {spec.scenario.name}"
          + (f" ({dims - free} of zero width fixed)" if free < dims else "") + f", objective {','.join(objective)}"
          + (f", guided by {', '.join(guides)}" if guides else "")
          + f", budget {budget} simulations, seed {args.seed}", flush=True)
    from harness.campaigns.engine import ConnectError

    try:
        with sigint_flag() as interrupted:
            result = falsify.execute(spec, out, budget=budget, optimizer=args.optimizer, objective=args.objective,
                                     guides=guides, seed=args.seed, shrink=args.shrink,
                                     shrink_tolerance=tolerance, minimise=args.minimise, workers=args.workers,
                                     scheduler=args.scheduler, interrupted=interrupted,
                                     progress=lambda line: print(line, file=sys.stderr, flush=True))
    except (ConnectError, OptimizerError) as exc:  # an optimiser that cannot be made, or asks for nonsense
        raise InputError(str(exc)) from None
    best = result["best"]
    written = [f"{out}/{f}" for f in ("evaluations.parquet", "falsification.json", "arch.csv")]
    if result["judged"] == 0:  # nothing was tested: not a pass
        raise InputError(f"{args.file}: no evaluation of {result['simulations_run']} judged the objective "
                         f"{args.objective} (every point refused by the scenario rules, lost, or not judging it); "
                         f"see {out}/evaluations.parquet")
    if result["interrupted"]:
        print(f"interrupted after {result['simulations_run']} simulations; the files hold the search so far",
              file=sys.stderr)
    if not result["falsified"]:
        what = "no counterexample" + (f"; the best objective {best['objective']:+.4g} ({best['verdict']})"
                                      if best and best["objective"] is not None else "")
        print(f"{what} in {result['simulations_run']} simulations ({result['wall_time_s']:.1f} s); wrote "
              f"{', '.join(written)}")
        return EXIT_INCONCLUSIVE if result["interrupted"] else EXIT_OK  # interrupted: the budget was not searched
    replayed = result["replayed"]
    objective = "-" if best["objective"] is None else f"{best['objective']:+.4g}"
    print(f"FALSIFIED at simulation {result['simulations']} of {budget}: objective {objective} "
          f"({best['verdict']}), run {best['run_id']}")
    if best.get("error"):
        print(f"note: the controller raised in that run: {best['error']}; a bug in the code under test stops the "
              "run, which counts as failed (its traceback: counterexample/error.txt)")
    if best.get("fault") == "timeout":
        print("note: that run took longer than its time limit (the fault timeout): a controller that hangs or is too "
              "slow stops the run, which counts as failed, as its exception would")
    shrunk = result.get("shrink")
    if shrunk and shrunk.get("text"):
        print(f"shrunk toward the nominal scenario in {shrunk['simulations']} simulations (within "
              f"{shrunk['tolerance']:g} of each axis's range of the boundary"
              + ("" if shrunk["complete"] else "; stopped at its limit, not at the boundary") + f"): {shrunk['text']}"
              + (f"; as found: {out}/found.toml" if result.get("counterexample") else ""))
    elif shrunk and shrunk.get("skipped"):
        print(f"not shrunk: {shrunk['skipped']}")
    elif shrunk and shrunk.get("interrupted"):
        print("shrinking interrupted: the counterexample is handed over as found", file=sys.stderr)
    if replayed and replayed["equal"] and best.get("fault") == "timeout":
        print(f"the counterexample times out again in a fresh process: {out}/counterexample/ "
              f"(cybership-harness run {out}/counterexample.toml)")
    elif replayed and replayed["equal"]:
        print(f"the counterexample replays bit for bit in a fresh process: {out}/counterexample/ "
              f"(cybership-harness run {out}/counterexample.toml)")
    else:
        why = "; ".join((replayed or {}).get("differences") or (replayed or {}).get("why") or ["not replayed"])
        print(f"error: the counterexample did not replay as found: {why}", file=sys.stderr)
        print(f"wrote {out}/counterexample.toml, {', '.join(written)}")
        return EXIT_INCONCLUSIVE  # a counterexample that does not replay is no answer
    print(f"wrote {out}/counterexample.toml, {', '.join(written)}; view it with: rerun "
          f"{out}/counterexample/recording.rrd")
    return EXIT_FAILED


def _show_traceback(text: str | None, title: str) -> None:
    """The user's traceback on stderr, under a title line."""
    if text:
        sys.stdout.flush()  # after what the command printed so far
        print(f"{title}:", file=sys.stderr)
        print(text.rstrip("\n"), file=sys.stderr)


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    _STATE["debug"] = bool(args.debug)
    if args.command == "run":
        from harness.loop.runner import sigint_flag

        with sigint_flag():  # Ctrl-C from here on stops the run between steps, with its results written
            return _dispatch(args)
    return _dispatch(args)


def _dispatch(args) -> int:
    from harness.scenarios.scenario import ScenarioError

    try:
        return {"run": _cmd_run, "plot": _cmd_plot, "scenarios": _cmd_scenarios, "fields": _cmd_fields,
                "models": _cmd_models, "controllers": _cmd_controllers, "optimizers": _cmd_optimizers, "signals": _cmd_signals, "judge": _cmd_judge,
                "convergence": _cmd_convergence, "campaign": _cmd_campaign, "compare": _cmd_compare,
                "falsify": _cmd_falsify, "estimate": _cmd_estimate}[
            args.command
        ](args)
    except ScenarioError as exc:
        for line in str(exc).splitlines():
            print(f"error: {line}", file=sys.stderr)
        if exc.user_traceback is not None:  # the user's own code raised: where, in their files
            _show_traceback(exc.full_traceback if _STATE["debug"] else exc.user_traceback,
                            "the traceback of your code" + ("" if _STATE["debug"] else
                                                            " (--debug shows the harness's frames too)"))
        return EXIT_INVALID
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INVALID
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `cybership-harness fields | head`: the reader has what it wanted
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error when Python flushes stdout
        return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
