"""The realizable page's target table is generated, never typed: docs/controllers/realizable.md holds
results/realizable/targets.md between its markers, and that table is what the script renders from
the runs' verdicts in targets.json (no runs: ``--merge``)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _script():
    spec = importlib.util.spec_from_file_location("realizable_targets", ROOT / "experiments" / "realizable_targets.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_page_table_is_the_scripts_rendering_of_the_recorded_verdicts(tmp_path):
    rt = _script()
    assert rt.main(["--merge", str(ROOT / "results" / "realizable"), "--out", str(tmp_path)]) == 0
    table = (tmp_path / "targets.md").read_text()
    assert table == (ROOT / "results" / "realizable" / "targets.md").read_text()
    page = (ROOT / "docs" / "controllers" / "realizable.md").read_text()
    inside = page.partition(rt.START)[2].partition(rt.END)[0]
    assert inside.endswith(table) and "| realizable |" in table


def test_a_cell_counts_the_seeds_holding_each_verdict():
    rt = _script()
    ok = {"holds_constraints": True, "holds_tracking": True, "holds_stability": True, "crossed": None,
          "tracking_m": 0.012, "saturated_frac": 0.0, "saved": {"p": 0.9, "att": 0.5}}
    crossed = {**ok, "holds_constraints": False, "crossed": ["att1", 0.31], "tracking_m": 0.015,
               "saved": {"p": 0.8, "att": 0.4}}
    diverged = {**ok, "holds_constraints": False, "holds_tracking": False, "holds_stability": False,
                "crossed": ["att2", 0.2], "tracking_m": 0.9}
    text = rt.cell([ok, crossed, diverged])
    assert text.startswith("constraints 1/3, tracking 2/3, stable 2/3; first crossing att2 at 0.20 s")
    assert "max err 15.0 mm" in text and "saved p 80 %, att 40 %" in text  # stable seeds only, the worst
