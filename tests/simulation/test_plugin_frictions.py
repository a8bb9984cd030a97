"""What a controller written from the docs meets: the CLI finds its module in the current
directory, a method with the protocol's old signature is one line naming the new one, and the
bounds its Params declare are checked for it (scalar and per-agent)."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import numpy as np
import pytest

from quavmj.config.controller_kinds import SIGNATURES, check_protocol, resolve
from quavmj.config.scenario import load_scenario
from quavmj.config.schema import ConfigError

PLUGIN = textwrap.dedent('''
    from dataclasses import dataclass
    from quavmj.controllers.plugin_params import param

    class Bounded:
        @dataclass(frozen=True)
        class Params:
            kp: float | tuple[float, ...] = param(4.0, gt=0, unit="1/s^2", doc="gain")
            w: float = param(0.5, ge=0, le=1)
            free: float = -3.0
        kernel, kernel_args, loops, period = None, (), (), None
        def __init__(self, params, formation): pass
        def reset(self, t, obs, airframe, h): pass
        def step(self, k, t, obs, thrust, torque): pass

    class OldReset(Bounded):
        def reset(self, t, obs): pass

    class OldStep(Bounded):
        def step(self, k, t, obs, u): pass
''')


@pytest.fixture
def in_plugin_dir(tmp_path, monkeypatch):
    name = f"plugmod_{os.getpid()}_{tmp_path.name}".replace("-", "_")
    (tmp_path / f"{name}.py").write_text(PLUGIN)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", str(tmp_path))])
    yield name
    sys.modules.pop(name, None)


def test_a_module_in_the_current_directory_is_found_after_everything_installed(in_plugin_dir, tmp_path):
    cls = resolve(f"{in_plugin_dir}:Bounded")
    assert cls.__name__ == "Bounded" and sys.path[-1] == str(tmp_path)  # appended, never first


def test_an_installed_name_is_never_shadowed_by_the_current_directory(tmp_path, monkeypatch):
    (tmp_path / "json.py").write_text("raise RuntimeError('the current directory shadowed json')\n")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError, match="no attribute"):
        resolve("json:Nope")  # the standard library's json, found first
    assert str(tmp_path) not in sys.path


def test_the_cli_runs_a_controller_from_its_own_directory(tmp_path):
    """`quavmj run` from the controller's directory, with no PYTHONPATH (as the issue tried)."""
    (tmp_path / "mine.py").write_text(PLUGIN)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    exe = Path(sys.executable).parent / "quavmj"  # the console script: sys.path[0] is its bin folder, not here
    if not exe.exists():
        pytest.skip("no quavmj console script beside this interpreter")
    proc = subprocess.run([str(exe), "run", "paper", "--duration", "0.01", "--out", "r",
                           "--quiet", "--set", "controller.kind=mine:OldReset"], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip() == ("quavmj: error: controller.kind: 'mine:OldReset': reset(t, obs) does not match the "
                                   "protocol's reset(t, obs, airframe, h) (quavmj.controllers.interface, version 2)")


@pytest.mark.parametrize("cls, method", [("OldReset", "reset"), ("OldStep", "step")])
def test_an_old_signature_is_one_line_naming_the_expected_one(in_plugin_dir, cls, method):
    with pytest.raises(ConfigError) as err:
        resolve(f"{in_plugin_dir}:{cls}")
    line = str(err.value)
    assert "\n" not in line and line.startswith("controller.kind: ")
    assert f"{method}({', '.join(SIGNATURES[method])})" in line


def test_a_built_object_and_extra_optional_arguments_pass():
    class Flexible:
        n, signals, signal_layout = 1, None, {}

        def reset(self, t, obs, airframe, h, extra=None): ...

        def step(self, *args): ...

    check_protocol(Flexible, "Flexible", built=False)
    check_protocol(Flexible(), "Flexible")
    obj = Flexible()
    obj.step = lambda k, t: None  # an instance attribute with too few arguments
    with pytest.raises(ConfigError, match=r"step\(k, t\) does not match"):
        check_protocol(obj, "obj")


@pytest.mark.parametrize("overrides, message", [
    ({"controller.kp": -1.0}, "controller.kp: must be > 0, got -1.0"),
    ({"controller.kp": [1.0, 2.0, 0.0, 3.0]}, "controller.kp[2]: must be > 0, got 0.0"),
    ({"controller.w": 1.5}, "controller.w: must be <= 1, got 1.5"),
    ({"controller.w": -0.1}, "controller.w: must be >= 0, got -0.1"),
])
def test_declared_bounds_are_checked_for_every_entry(in_plugin_dir, overrides, message):
    with pytest.raises(ConfigError) as err:
        load_scenario("paper", {"controller.kind": f"{in_plugin_dir}:Bounded", **overrides})
    assert str(err.value) == message


def test_values_inside_the_bounds_and_undeclared_fields_pass(in_plugin_dir):
    sc = load_scenario("paper", {"controller.kind": f"{in_plugin_dir}:Bounded", "controller.kp": [1.0, 2.0, 3.0, 4.0],
                                 "controller.w": 1.0, "controller.free": -10.0})
    assert sc.controller.params.kp == (1.0, 2.0, 3.0, 4.0) and sc.controller.params.free == -10.0
    with pytest.raises(ConfigError, match="controller.w"):  # a float field refuses a list
        load_scenario("paper", {"controller.kind": f"{in_plugin_dir}:Bounded", "controller.w": [0.1, 0.2]})


def test_the_documented_template_declares_its_bounds():
    """docs/controllers/index.md's template refuses a negative gain through its declared bound."""
    import re

    page = (Path(__file__).resolve().parents[2] / "docs" / "controllers" / "index.md").read_text()
    code = re.search(r"```python\n(.*?)```", page, flags=re.DOTALL).group(1)
    scope: dict = {}
    exec(compile(code, "docs/controllers/index.md", "exec"), scope)  # noqa: S102
    from quavmj.config.tables.controller import check_bounds

    with pytest.raises(ConfigError, match=r"controller.kd: must be > 0, got -1.0"):
        check_bounds(scope["HoverPD"].Params(kd=-1.0))


class SeesYaw:
    """Records the desired yaw its formation carries."""

    @dataclasses.dataclass(frozen=True)
    class Params:
        pass

    kernel, kernel_args, loops, period = None, (), (), None
    seen: list = []

    def __init__(self, params, formation):
        self.n = len(formation.offsets)
        self.signals, self.signal_layout, self.transmitted = np.zeros((self.n, 0)), {}, np.zeros((self.n, 0))
        SeesYaw.seen.append(formation.yaw_d)

    def reset(self, t, obs, airframe, h):
        self.m, self.g = airframe.mass, airframe.gravity

    def step(self, k, t, obs, thrust, torque):
        thrust[:] = self.m * self.g
        torque[:] = 0.0


def test_the_desired_yaw_reaches_a_plugin_and_the_resolved_file_holds_it():
    from quavmj.config.scenario import dump_scenario, parse_scenario, scenario_hash
    from quavmj.simulation.compose import build_controller

    kind = f"{__name__}:SeesYaw"
    SeesYaw.seen.clear()
    build_controller(load_scenario("paper", {"controller.kind": kind}))
    build_controller(load_scenario("paper", {"controller.kind": kind, "agents.yaw_d": [0.0, 0.1, 0.2, 0.3]}))
    np.testing.assert_array_equal(SeesYaw.seen[0], [0.5] * 4)  # the paper's ψ_d (controllers/README.md §3)
    np.testing.assert_array_equal(SeesYaw.seen[1], [0.0, 0.1, 0.2, 0.3])
    sc = load_scenario("paper", {"controller.kind": kind})
    text = dump_scenario(sc)
    assert tomllib.loads(text)["agents"]["yaw_d"] == 0.5
    again = parse_scenario(tomllib.loads(text))
    assert again == sc and scenario_hash(again) == scenario_hash(sc) and dump_scenario(again) == text
    assert "yaw_d" not in tomllib.loads(dump_scenario(load_scenario("paper")))["agents"]  # built-ins: controller.psi_d
    with pytest.raises(ConfigError, match=r"agents.yaw_d"):
        load_scenario("paper", {"agents.yaw_d": [0.1, 0.2]})
