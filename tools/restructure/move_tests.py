"""Moves ``tests/test_*.py`` into folders that mirror the package (issue 35) and rewrites every path to them.

``python tools/restructure/move_tests.py [--apply | --rewrite-only]``. A test file keeps its name (names stay
unique across folders: pytest imports them by basename); what it computes from its own path (the repository
root, ``tests/data``) is adjusted for the extra level. Idempotent, like ``moves.py``; a file not in the table
stays where it is and is listed.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
TESTS = ROOT / "tests"

FOLDERS: dict[str, tuple[str, ...]] = {
    "controllers": ("baseline_lifecycle", "baseline_pid", "baseline_se3", "controller_barrier", "controller_closed_loop", "controller_constraints",
                    "controller_extraction", "controller_graph", "controller_kinematics", "controller_observer",
                    "controller_params", "controller_trigger", "conventions", "kernel_values", "permutation", "realizable",
                    "realizable_config", "realizable_loop"),
    "config": ("config_properties", "controller_kinds", "inert_keys", "scenario", "scenario_reference"),
    "physics": ("actuation", "aerodynamics", "airframe_sources", "disturbances", "physics_values", "physics_vs_model",
                "rotors", "scene", "sensing", "state"),
    "network": ("network", "command_stream"),
    "simulation": ("command_lag", "compile_notice", "constraint_reports", "controller_protocol", "controller_stages",
                   "envelope", "first_run", "shared_loop", "interruption", "kernels_are_used", "lean_runs", "memory_guard", "pipeline",
                   "plugin_frictions", "reference_runs", "run_faults", "runner", "short_runs", "stage_values",
                   "summary_values"),
    "outputs": ("dir_locks", "files", "full_disk", "mcap_export", "recording", "recording_counts", "recording_run",
                "video", "viewer_check", "loopback"),
    "studies": ("kill_resume", "ray_reaper", "reproduce", "robustness", "robustness_runs", "robustness_verdicts", "sweep",
                "sweep_orphans", "sweep_values"),
    "envs": ("env_action_types", "env_observation", "env_randomize", "env_values", "environment_failures", "envs",
             "train_hover", "vector_env"),
    "cli": ("bad_input", "cli", "error_hints", "out_dir"),
    "docs": ("realizable_docs", "docs_browser", "docs_code", "docs_generated", "docs_pointers", "docs_results", "readme", "readme_example"),
    "bench": ("bench_cold",),
    "package": ("cache_privacy", "code_dirs_private", "compile_groups", "controller_layering", "errors", "layering",
                "mutation_list", "public_api", "source_tree"),
}
WHERE = {f"test_{name}.py": folder for folder, names in FOLDERS.items() for name in names}

#: What a moved file computes from its own path, one level deeper now.
PATH_FIXES = (
    ("Path(__file__).resolve().parents[1]", "Path(__file__).resolve().parents[2]"),
    ("Path(__file__).resolve().parent.parent", "Path(__file__).resolve().parents[2]"),
    ('Path(__file__).parent / "data"', 'Path(__file__).resolve().parents[1] / "data"'),
    ("HERE = Path(__file__).parent\n", "HERE = Path(__file__).resolve().parents[1]  # tests/\n"),
    ("HERE = Path(__file__).resolve().parent\n", "HERE = Path(__file__).resolve().parents[1]  # tests/\n"),
    ("TESTS = Path(__file__).resolve().parent\n", "TESTS = Path(__file__).resolve().parents[1]\n"),
    ("sys.path.insert(0, str(Path(__file__).parent))", "sys.path.insert(0, str(Path(__file__).resolve().parents[1]))"),
)
_PATH = re.compile(r"(?<![\w/])tests/(test_\w+\.py)")


def _rewrite(text: str) -> str:
    return _PATH.sub(lambda m: f"tests/{WHERE[m.group(1)]}/{m.group(1)}" if m.group(1) in WHERE else m.group(0), text)


def main(argv: list[str]) -> int:
    if "--apply" in argv:
        for name, folder in WHERE.items():
            src, dst = TESTS / name, TESTS / folder / name
            if not src.exists():
                continue
            dst.parent.mkdir(exist_ok=True)
            subprocess.run(["git", "mv", str(src), str(dst)], cwd=ROOT, check=True)
            text = dst.read_text()
            for a, b in PATH_FIXES:
                text = text.replace(a, b)
            dst.write_text(text)
    if "--apply" in argv or "--rewrite-only" in argv:
        files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
        n = 0
        for rel in files:
            p = ROOT / rel
            if p.suffix not in {".py", ".md", ".toml", ".yml", ".yaml", ".txt", ""} or not p.is_file():
                continue
            try:
                text = p.read_text()
            except UnicodeDecodeError:
                continue
            new = _rewrite(text)
            if new != text:
                p.write_text(new)
                n += 1
        print(f"rewrote {n} files")
    left = sorted(p.name for p in TESTS.glob("test_*.py"))
    if left:
        print("not in the table, left in tests/:", ", ".join(left))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
