"""Regenerate the paper scenario's golden summary: ``python tests/regenerate_golden.py``.

Runs ``scenarios/paper_2014.toml`` (about a minute) and writes ``tests/golden/paper_2014.json``: its verdicts and
the key metrics that ``tests/test_golden.py`` holds every later run to. Commit the file with the change that moved
them, and say why in the commit message.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

GOLDEN = Path(__file__).resolve().parent / "golden" / "paper_2014.json"


def golden_view(summary: dict) -> dict:
    """What is kept: every verdict's passed and margin, and the metrics the paper's figures show."""
    return {
        "scenario": summary["scenario"],
        "passed": summary["passed"],
        "verdicts": {k: {"passed": v["passed"], "margin": v["margin"]} for k, v in summary["verdicts"].items()},
        "metrics": {
            "growth": summary["verdicts"]["bounded"]["detail"]["growth"]["ratio"],
            "min_distance": summary["verdicts"]["no_collision"]["detail"]["min_distance"],
            "max_link_distance": summary["verdicts"]["connectivity"]["detail"]["max_link_distance"],
            "final_distance_to_q0": summary["metrics"]["final_distance_to_q0"],
            "first_entry_time": summary["verdicts"]["region_tracking"]["detail"]["first_entry_time"],
        },
    }


def main() -> None:
    from harness.loop import runner
    from harness.resources import bundled_scenarios
    from harness.scenarios.scenario import load

    result = runner.execute(load(bundled_scenarios()["paper_2014"]))
    GOLDEN.parent.mkdir(exist_ok=True)
    GOLDEN.write_text(json.dumps(golden_view(json.loads(json.dumps(result.summary(), default=float))), indent=2) + "\n")
    print(f"wrote {GOLDEN}")


if __name__ == "__main__":
    main()
