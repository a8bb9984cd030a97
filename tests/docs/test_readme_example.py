"""The controllers page's minimal controller, extracted verbatim from docs/controllers/index.md and flown by kind."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest

import quavmj

PAGE = Path(__file__).resolve().parents[2] / "docs" / "controllers" / "index.md"


@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_the_documented_controller_runs_by_module_and_class(tmp_path, monkeypatch):
    text = PAGE.read_text()
    code = re.search(r"```python\n(.*?)```", text, flags=re.S).group(1)
    (tmp_path / "readme_controller.py").write_text(code)
    monkeypatch.syspath_prepend(str(tmp_path))
    res = quavmj.run("paper", overrides={"duration": 8.0, "disturbance": [],
                                          "controller.kind": "readme_controller:HoverPD", "controller.kp": 5.0})
    assert res.ok, res.message
    err = np.linalg.norm(res.series["pos"] - res.series["ref_pos"], axis=2)
    assert err[0].min() > 0.4 and err[-1].max() < 0.01  # from 0.5 m off to the moving formation
    np.testing.assert_allclose(res.series["pos_err"][-1], (res.series["pos"] - res.series["ref_pos"])[-1], atol=1e-12)
    sys.modules.pop("readme_controller", None)
