"""Numbers a page states from a results file it names must equal that file's: the training paragraph
of docs/environments.md is written from docs/environments/train_hover.json by
experiments/train_hover_report.py, and this keeps the page from drifting when the experiment is re-run
(or from being typed)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"


def _report():
    spec = importlib.util.spec_from_file_location("train_hover_report", ROOT / "experiments" / "train_hover_report.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_training_paragraph_is_what_train_hover_json_holds():
    rep = _report()
    page = (DOCS / "environments.md").read_text()
    run = json.loads((DOCS / "environments" / "train_hover.json").read_text())
    assert rep.page_block(page) == rep.block(run), "run python experiments/train_hover_report.py"
    # and the paragraph states the json's headline numbers (a generator that dropped them would fail here)
    text = rep.paragraph(run)
    for stated in (f"Measured {run['date_utc']} UTC", f"{run['samples'] / 1e3:.0f} k samples",
                   f"**{100 * run['final']['hover_error_m']:.1f} cm**", f"{run['train_cpu_s'] / 60:.1f} CPU-min",
                   f"{run['minutes_used']:.1f} min of wall clock", run["command"]):
        assert stated in text, stated
