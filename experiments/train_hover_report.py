"""The training paragraph of docs/environments.md, written from ``docs/environments/train_hover.json``
(never typed): ``python experiments/train_hover_report.py`` rewrites the block between the page's
``<!-- train_hover: begin -->`` and ``<!-- train_hover: end -->`` markers; ``tests/docs/test_docs_results.py``
checks the page's block is what this writes from the json. Needs no torch (reads the json only).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "environments.md"
RESULT = ROOT / "docs" / "environments" / "train_hover.json"
BEGIN, END = "<!-- train_hover: begin -->", "<!-- train_hover: end -->"


def _cm(x: float | None) -> str:
    return "none" if x is None else f"{100 * x:.1f} cm"


def paragraph(run: dict) -> str:
    """The measured paragraph (markdown) of one ``train_hover.json``."""
    w = run["env_kwargs"]["reward_weights"]
    ppo = run["ppo"]
    final, target = run["final"], run["target_m"]
    evals = [e for e in run["evals"] if e is not final and e.get("samples") != final["samples"]]
    curve = ", ".join(f"{_cm(e['hover_error_m'])} ({e['survived']}/{e['episodes']} flown) at {e['samples'] / 1e3:.0f} k"
                      for e in evals)
    cpu_min, wall_min = run["train_cpu_s"] / 60.0, run["minutes_used"]
    reached = run.get("reached_target")
    rate = run["samples"] / run["train_cpu_s"]
    verdict = (f"**The {100 * target:.0f} cm target was reached** after {reached['samples'] / 1e3:.0f} k samples "
               f"({reached['cpu_s'] / 60:.1f} CPU-min of training)." if reached else
               f"**The {100 * target:.0f} cm target was not reached** within the budget.")
    lines = [
        f"Command: `{run['command']}`. PPO (stable-baselines3, MLP {'×'.join(map(str, ppo['policy_kwargs']['net_arch']))}, "
        f"one torch thread) on `quavmj/Hover-v0` with `action_type=\"attitude\"` at "
        f"{1 / run['env_kwargs']['control_period']:.0f} Hz, {run['env_kwargs']['overrides']['duration']:g} s training "
        f"episodes, its reset draws and its paper disturbances; one policy shared by the four agents "
        f"({run['copies']} environments give {4 * run['copies']} samples per step); observations and rewards "
        f"normalised (`VecNormalize`); gamma {ppo['gamma']}, learning rate {ppo['learning_rate']:g}, "
        f"{ppo['n_steps']} steps per environment per update; reward weights "
        + ", ".join(f"{k} {v:g}" for k, v in w.items()) + ".",
        "",
        f"Measured {run['date_utc']} UTC on this {run['cpus']}-core machine shared with the other jobs "
        f"(load average {run['load_before'][0]:.1f} before, {run['load_after'][0]:.1f} after): budget "
        + (f"{run['cpu_minutes_budget']:g} CPU-min of training" if run.get("cpu_minutes_budget") is not None else "")
        + f" or {run['minutes_budget']:g} min of wall clock, whichever first; used **{cpu_min:.1f} CPU-min in "
        f"{wall_min:.1f} min of wall clock**, {run['samples'] / 1e3:.0f} k samples "
        f"({rate:.0f} per CPU-second of training); the process had {100 * run['cpu_share']:.0f} % of one core "
        f"over the run, and the evaluations during it took {run['eval_cpu_s'] / 60:.1f} CPU-min more.",
        "",
        f"Hover error (‖p − p_ref‖ over t ∈ [{run['settle_s']:g}, 3] s, mean over the agents and "
        f"{final['episodes']} unseen seeds, deterministic policy): {curve}; final "
        f"**{_cm(final['hover_error_m'])}** (worst episode {_cm(final['hover_error_max_m'])}), "
        f"{final['survived']}/{final['episodes']} evaluation episodes flew their 3 s. {verdict} "
        f"Random actions: mean return {run['random']['mean_return']:.0f} per agent, episodes ending after "
        f"{run['random']['mean_length_s']:.1f} s.",
    ]
    return "\n".join(lines)


def block(run: dict) -> str:
    return f"{BEGIN}\n{paragraph(run)}\n{END}"


def page_block(text: str) -> str:
    """The page's current block (markers included)."""
    a, b = text.index(BEGIN), text.index(END) + len(END)
    return text[a:b]


def main() -> int:
    run = json.loads(RESULT.read_text())
    text = PAGE.read_text()
    new = text.replace(page_block(text), block(run))
    if new != text:
        PAGE.write_text(new)
        print(f"{PAGE.relative_to(ROOT)}: updated")
    return 0


if __name__ == "__main__":
    sys.exit(main())
