"""Numbers a page states from a results file it names must equal that file's (they are typed in the
prose, so this is what keeps them from drifting when the experiment is re-run)."""

from __future__ import annotations

import json
from pathlib import Path

DOCS = Path(__file__).resolve().parents[2] / "docs"


def test_the_training_paragraph_states_what_train_hover_json_holds():
    page = (DOCS / "environments.md").read_text()
    run = json.loads((DOCS / "environments" / "train_hover.json").read_text())
    stated = {
        "date": f"Measured {run['date_utc']} UTC",
        "samples": f"{round(run['samples'] / 1000)} k samples",
        "hover error": f"**{run['final']['hover_error_m']:.2f} m**",
        "random return": f"(−{abs(round(run['random']['mean_return']))},",
        "random episode length": f"ending after {run['random']['mean_length_s']:.1f} s",
        "budget": f"in {run['minutes_budget']:g} min",
    }
    missing = {what: text for what, text in stated.items() if text not in page}
    assert not missing, f"docs/environments.md does not say what train_hover.json holds: {missing}"
    assert run["final"]["survived"] == run["final"]["episodes"] and "every evaluation\nepisode flew its 3 s" in page
