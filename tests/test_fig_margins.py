"""fig_margins.png of a campaign (harness/outputs/plots.py): a campaign that varies many values (the 8 vessels'
initial poses: 24) gets a figure of bounded height, with the rows of the values most influential on a margin."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from harness.outputs.plots import MAX_VARIED_ROWS, plot_margins, shown_columns

ROW_PX = 2.5 * 72  # a row of panels: 2.5 in at 72 dpi
POSES = [f"fleet.initial_eta[{i}][{c}]" for i in range(8) for c in range(3)]


def _rows(n=40, seed=0):
    """Campaign-like table rows: 24 pose offsets and 2 damping factors, no_collision's margin driven by
    initial_eta[1][2], region_tracking's by initial_eta[5][2] (against it), the rest noise."""
    rng = np.random.default_rng(seed)
    columns = POSES + ["truth.linear_damping", "truth.nonlinear_damping"]
    rows = []
    for k in range(n):
        r = {"run_id": f"r{k}", "index": k, "status": "done", "fault": None}
        r.update({c: float(rng.uniform(-0.3, 0.3)) for c in columns})
        r["no_collision.margin"] = 0.5 + 2.0 * r[POSES[5]] + 0.05 * rng.normal()
        r["region_tracking.margin"] = 0.1 - 0.3 * r[POSES[17]] + 0.01 * rng.normal()
        rows.append(r)
    return rows, columns


def _rank_correlation(x, y):
    """Spearman's rho by hand (continuous values, no ties): Pearson's r of the ranks."""
    rx, ry = np.argsort(np.argsort(x)), np.argsort(np.argsort(y))
    return float(np.corrcoef(rx, ry)[0, 1])


def test_many_varied_values_give_a_figure_of_bounded_height_with_the_most_influential_rows(tmp_path):
    rows, columns = _rows()
    path = plot_margins(rows, columns, tmp_path / "fig_margins.png")
    width, height = Image.open(path).size
    assert height == pytest.approx((1 + MAX_VARIED_ROWS) * ROW_PX, abs=2)  # 1620 px, not 27 rows' 4860 px
    assert height < 1700 and width == pytest.approx(2 * 3.4 * 72, abs=2)
    shown, rho = shown_columns(rows, columns, ["no_collision", "region_tracking"])
    assert len(shown) == MAX_VARIED_ROWS and set(rho) == set(columns)
    expected = {c: max(abs(_rank_correlation([r[c] for r in rows], [r[f"{v}.margin"] for r in rows]))
                       for v in ("no_collision", "region_tracking")) for c in columns}
    for c in columns:
        assert rho[c] == pytest.approx(expected[c], abs=1e-12)
    ranked = sorted(columns, key=lambda c: -expected[c])
    assert shown == ranked[:MAX_VARIED_ROWS]
    assert shown[:2] == [POSES[5], POSES[17]] or shown[:2] == [POSES[17], POSES[5]]  # the two that drive a margin


def test_a_few_varied_values_are_all_drawn_in_table_order(tmp_path):
    rows, columns = _rows(n=12)
    few = columns[:3]
    shown, rho = shown_columns(rows, few, ["no_collision"])
    assert shown == few and rho == {}
    height = Image.open(plot_margins(rows, few, tmp_path / "few.png")).size[1]
    assert height == pytest.approx((1 + 3) * ROW_PX, abs=2)


CAMPAIGN = """name = "poses"
scenario = "paper_2014"
sampler = "monte_carlo"
runs = 6
seed = 3
duration = 1.0

[[vary]]
key = "fleet.initial_eta"
offset = [0.1, 0.1, 0.1]

[[vary]]
key = "truth.linear_damping"
low = 0.8
high = 1.2
"""


@pytest.mark.slow  # a Dask cluster
def test_a_campaign_over_initial_poses_writes_a_figure_of_bounded_height(tmp_path):
    import pyarrow.parquet as pq

    from harness.campaigns.engine import varied_columns
    from harness.cli import main

    path = tmp_path / "poses.toml"
    path.write_text(CAMPAIGN)
    out = tmp_path / "out"
    main(["campaign", str(path), "--out", str(out), "--workers", "1", "--record", "none"])
    rows = pq.read_table(out / "results.parquet").to_pylist()
    done = [r for r in rows if r["status"] == "done"]
    varied = [c for c in varied_columns(rows) if len({r.get(c) for r in done}) > 1]
    assert len(varied) > MAX_VARIED_ROWS  # 24 pose elements and the damping (and the seed, when it varies)
    height = Image.open(out / "fig_margins.png").size[1]
    assert height == pytest.approx((1 + MAX_VARIED_ROWS) * ROW_PX, abs=2)
