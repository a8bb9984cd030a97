"""The generated pages of the site (tools/docs/generate.py) are what the code gives now: the CLI
reference from the parser, the pipeline table from PIPELINE, the scenario keys from the dataclasses."""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("docs_generate", ROOT / "tools" / "docs" / "generate.py")
generate = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(generate)


def test_every_generated_block_is_current():
    stale = generate.stale()
    assert not stale, f"{stale} are out of date: run `{generate.COMMAND}` from the repository root"


def test_update_rewrites_only_the_blocks_and_then_nothing(tmp_path):
    for page in generate.PAGES:
        (tmp_path / page).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(ROOT / page, tmp_path / page)
    page = tmp_path / "docs" / "cli.md"
    name = next(n for p, n, _ in generate.BLOCKS if p == "docs/cli.md")
    text = generate.replace(page.read_text(), name, "stale")
    page.write_text("before\n" + text + "after\n")
    assert generate.stale(tmp_path) == ["docs/cli.md"]
    assert generate.update(tmp_path) == ["docs/cli.md"]
    got = page.read_text()
    assert got.startswith("before\n") and got.endswith("after\n") and "stale" not in got
    assert generate.update(tmp_path) == [] and generate.stale(tmp_path) == []


def test_the_cli_reference_has_every_command_and_option():
    """Independent of the generator: every subcommand and every `quavmj run` option appears."""
    from cli_expectations import RUN_OPTIONS, SUBCOMMANDS

    text = (ROOT / "docs" / "cli.md").read_text()
    assert all(f"## quavmj {c}\n" in text for c in SUBCOMMANDS)
    run = text.split("## quavmj run\n", 1)[1].split("\n## ", 1)[0]
    assert all(o in run for o in RUN_OPTIONS)


def test_the_pipeline_table_lists_every_stage_in_order():
    from quavmj.simulation.pipeline import PIPELINE

    text = generate.block((ROOT / "docs" / "architecture.md").read_text(), "pipeline")
    rows = [line.split("|")[2].strip() for line in text.splitlines() if line.startswith("| ") and line[2].isdigit()]
    assert [r.split("`")[1] for r in rows] == [s.name for s in PIPELINE]


def test_a_missing_block_is_an_error():
    with pytest.raises(ValueError, match="cli-reference:begin"):
        generate.block("# no block here\n", "cli-reference")
