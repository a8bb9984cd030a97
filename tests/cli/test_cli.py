"""`quavmj run` on bad input: exit 2, one line on stderr naming the key, no traceback, no files."""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from cli_expectations import RUN_OPTIONS, SUBCOMMANDS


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
         "initial state: outside constraint group p1 for agent 3, axis z"),
    ],
)
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys, args, key):
    """In process (the console script's own line is tests/cli/test_bad_input.py's): exit code 2, one line."""
    from quavmj.cli import main

    out = tmp_path / "run"
    code = main(["run", "--out", str(out), "--quiet", *args])
    err = capsys.readouterr().err
    assert code == 2, err
    assert key in one_error_line(subprocess.CompletedProcess([], code, "", err))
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


def _parser(name: str) -> argparse.ArgumentParser:
    """The parser of ``quavmj`` (name "quavmj") or of ``quavmj NAME``, as the command builds it."""
    from quavmj.cli.entry import build_parser

    top = build_parser([] if name == "quavmj" else [name])
    if name == "quavmj":
        return top
    sub = next(a for a in top._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[name]


@pytest.mark.parametrize("name", ("quavmj", *SUBCOMMANDS))
def test_every_option_and_command_has_plain_text_help(name):
    """Each option, argument and subcommand says what it is, in plain text (no reST ``markup``)."""
    parser = _parser(name)
    undocumented = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):  # its commands carry the help
            undocumented += [c.dest for c in action._choices_actions if not c.help]
        elif not action.help or action.help == argparse.SUPPRESS:
            undocumented.append("/".join(action.option_strings) or action.dest)
    assert not undocumented, f"quavmj {name}: no help for {undocumented}"
    text = parser.format_help()
    assert "``" not in text and ":func:" not in text and ":class:" not in text, text


def test_a_run_directory_given_as_the_scenario_points_at_its_file(tmp_path):
    (tmp_path / "scenario.toml").write_text('name = "x"\n')
    proc = quavmj("run", str(tmp_path), "--out", str(tmp_path / "run"), "--quiet")
    assert proc.returncode == 2
    assert one_error_line(proc) == (f"quavmj: error: scenario: {tmp_path}: is a directory, not a TOML file "
                                    f"(its scenario is {tmp_path / 'scenario.toml'})")
    assert not (tmp_path / "run").exists()


def test_a_user_controller_object_missing_a_member_is_named(tmp_path):
    """Passed as an object (quavmj.run(controller=...)), the same check as by kind: the member named."""
    import quavmj
    from quavmj.config.schema import ConfigError

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    try:
        from incomplete_controller import NoLayout
    finally:
        sys.path.pop(0)
    ctrl = NoLayout(NoLayout.Params(), type("F", (), {"offsets": [[0, 0, 0]] * 4})())
    with pytest.raises(ConfigError, match=r"^controller: 'NoLayout' does not implement the controller protocol "
                                          r"\(no signal_layout;"):
        quavmj.run("paper", overrides={"duration": 0.01}, controller=ctrl, out_dir=tmp_path / "run")
    assert not (tmp_path / "run").exists()


def test_bench_prints_each_line_into_a_pipe_as_it_is_measured(tmp_path):
    """Piped (no TTY), `quavmj bench` must not hold its table in a buffer until it ends: the first
    line has to arrive while the command is still measuring (here: a stand-in that then sleeps)."""
    import select

    script = tmp_path / "slow_bench.py"
    script.write_text(
        "import sys, time\n"
        "import quavmj.bench.rows as b\n"
        "def measuring(sizes, repeats, quick, log):\n"
        "    log('first row')\n"
        "    time.sleep(60)\n"
        "    return {}\n"
        "b.run_bench = measuring\n"
        "from quavmj.cli import main\n"
        "sys.exit(main(['bench', '--quick', '--sizes', '4']))\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}  # a user's default: buffered pipes
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                            text=True, env=env)
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 45)
        assert ready, "nothing on the pipe while bench runs"
        assert proc.stdout.readline() == "first row\n"
        assert proc.poll() is None  # still measuring: the line was not written at exit
    finally:
        proc.kill()
        proc.wait()
        proc.stdout.close()
