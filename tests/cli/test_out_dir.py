"""The default output folder (``quavmj run`` without ``--out``): ``runs/<scenario>-<stamp>``, then
``-2``, ``-3`` … while that second's names are taken, as its docstring and the CLI help say."""

from __future__ import annotations

import time

from quavmj.cli.run import default_out_dir


def test_taken_names_get_minus_2_then_minus_3(tmp_path, monkeypatch):
    monkeypatch.setattr(time, "strftime", lambda fmt, *a: "20260101-120000")
    first = default_out_dir("scenarios/paper.toml", tmp_path)
    assert first == tmp_path / "paper-20260101-120000"
    first.mkdir()
    second = default_out_dir("paper", tmp_path)
    assert second.name == "paper-20260101-120000-2", f"the second run of that second: {second.name}"
    second.mkdir()
    third = default_out_dir("paper", tmp_path)
    assert third.name == "paper-20260101-120000-3", f"the third: {third.name}"
    (tmp_path / "paper-20260101-120000-3").write_text("")  # a file of that name is taken too
    assert default_out_dir("paper", tmp_path).name == "paper-20260101-120000-4"
