"""`quavmj run` on bad input: exit 2, one line on stderr naming the key, no traceback, no files."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest


def quavmj(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "quavmj.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=600)


def one_error_line(proc: subprocess.CompletedProcess) -> str:
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("quavmj: error: "), lines
    assert "Traceback" not in proc.stderr
    return lines[0]


@pytest.mark.parametrize(
    "args, key",
    [
        (["--set", "physics.timestep=0"], "physics.timestep: must be > 0 s"),
        (["--set", "airframe.mass=-1.4"], "airframe.mass: must be > 0 kg"),
        (["--set", "agents.mass=[1.4, 1.4, 1.4]"], "agents.mass: expected shape [4]"),
        (["--set", "nonsense.key=1"], "nonsense: unknown key"),
        (["--duration", "1.0001"], "duration: 1.0001 s is not a multiple of physics.timestep"),
        (["--set", "controller.observer_p.gamma=[1, 1, 1.5]"],
         "observer_p.gamma: gains (1.0, 1.0, 1.5) for agent 0 are not Hurwitz"),
        (["--set", "graph.kind='custom'", "--set", "graph.adjacency=[[0,0,0,0],[0,0,0,0],[0,0,0,0],[0,0,0,0]]",
          "--set", "graph.pinning=[1,1,1,0]"], "agents [3] cannot receive the leader's state"),
        (["--set", "agents.init_pos=[[1,-1,0],[-1,1,0],[2,-2,0],[-2,2,5]]"],
         "initial state outside constraint group p1 for agent 3, axis z"),
    ],
)
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, args, key):
    out = tmp_path / "run"
    proc = quavmj("run", "--out", str(out), "--quiet", *args)
    assert proc.returncode == 2, proc.stderr
    assert key in one_error_line(proc)
    assert not out.exists()


def test_malformed_toml(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[physics\ntimestep = 0.001\n")
    proc = quavmj("run", str(bad), "--out", str(tmp_path / "run"), "--quiet")
    assert proc.returncode == 2
    assert "malformed TOML" in one_error_line(proc)


def test_existing_output_directory_is_refused(tmp_path):
    proc = quavmj("run", "--out", str(tmp_path), "--quiet", "--duration", "0.01")
    assert proc.returncode == 2
    assert "--force" in one_error_line(proc)


def test_unwritable_output_directory(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    proc = quavmj("run", "--out", str(blocker / "run"), "--quiet", "--duration", "0.01")
    assert proc.returncode == 2
    assert "not a directory" in one_error_line(proc)


#: The subcommands of quavmj/cli.py, in the order ``quavmj --help`` lists them.
SUBCOMMANDS = ("run", "view", "reproduce", "sweep", "bench", "compare", "cache")
#: The options of ``quavmj run`` that the README's "Running" section documents.
RUN_OPTIONS = ("--out", "--trigger", "--observer", "--init", "--duration", "--seed", "--record", "--strict", "--set",
               "--force", "--quiet")  # fmt: skip


def test_help_lists_the_subcommands():
    proc = quavmj("--help")
    assert proc.returncode == 0, proc.stderr
    # The COMMAND block: one line per subcommand, its name indented by four spaces.
    block = proc.stdout.split("\n  COMMAND\n", 1)[1].split("\n\n", 1)[0]
    listed = tuple(line.split()[0] for line in block.splitlines() if re.match(r"    \S", line))
    assert listed == SUBCOMMANDS, proc.stdout


def test_run_help_lists_every_documented_option():
    proc = quavmj("run", "--help")
    assert proc.returncode == 0, proc.stderr
    listed = set(re.findall(r"^  (?:-[a-z], )?(--[a-z][a-z-]*)", proc.stdout, flags=re.MULTILINE))
    assert listed == {"--help", *RUN_OPTIONS}, proc.stdout


@pytest.mark.parametrize("name", SUBCOMMANDS)
def test_each_subcommand_help_exits_0(name):
    proc = quavmj(name, "--help")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith(f"usage: quavmj {name} "), proc.stdout
    assert proc.stderr == ""
