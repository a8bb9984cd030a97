"""``quavmj compare``: the paper's controller beside the baselines, on the paper scenario.

Five 40 s runs of the paper scenario (its disturbances, constraints and airframe): the paper's
controller under AETM, fixed-threshold and time-driven triggering, geometric SE(3) tracking and
cascaded PID (``controllers/baselines``), each at its default gains. Every number of the table is
computed from the run files: tracking error after ``settle_s`` (max and RMS, worst agent), the
tightest margin of each constraint group and its first violation, the peak tilt and body rate,
agent 1 (QUAV 2)'s torque-loop transmissions and the control effort ∫‖τ‖² dt, ∫F² dt (mean over agents).
``compare.md`` says in words where a baseline beats the paper's controller and where it breaks a
constraint; ``compare.csv`` has every agent; ``compare_tracking.png`` the tracking errors.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from quavmj.outputs.labels import agent_label
from quavmj.outputs.rundir.data import RunData
from quavmj.outputs.rundir.files import check_out_dir, prepare_out_dir, write_atomic, write_png_atomic
from quavmj.studies.paper.experiments import Experiment

__all__ = ["CONTROLLERS", "compare", "metrics_of"]

GROUPS = ("p1", "p2", "att1", "att2")
UNITS = {"p1": "m", "p2": "m/s", "att1": "rad", "att2": "rad/s"}

CONTROLLERS = (
    Experiment("paper_aetm", {"controller.trigger": "aetm"}, "paper's controller, AETM"),
    Experiment("paper_fixed", {"controller.trigger": "fixed"}, "paper's controller, fixed threshold"),
    Experiment("paper_time", {"controller.trigger": "time"}, "paper's controller, time-driven"),
    Experiment("se3", {"controller.kind": "se3"}, "geometric SE(3) (Lee et al. 2010), time-driven"),
    Experiment("pid", {"controller.kind": "pid"}, "cascaded PID (DSLPIDControl style), time-driven"),
)


def metrics_of(run: RunData) -> dict[str, Any]:
    """The comparison's numbers for one run directory (worst agent, and agent 1 (QUAV 2)'s transmissions)."""
    s = run.summary
    agents = s["agents"]
    t, h = run.t, run.h
    late = t >= s.get("settle_s_used", s["settle_s"])  # summaries before settle_s_used: settle_s

    def worst(key, fn=max):
        vals = [a[key] for a in agents if a.get(key) is not None]
        return fn(vals) if vals else None

    out: dict[str, Any] = {"status": s["status"], "message": s["message"], "sim_s": s["sim_s"],
                           "max_track_err": worst("max_track_err"), "rms_track_err": worst("rms_track_err")}
    for g in GROUPS:
        margins = [a["min_margin"][g] for a in agents if a["min_margin"][g] is not None]
        firsts = [(a["first_violation_s"][g], a["agent"]) for a in agents if a["first_violation_s"][g] is not None]
        out[f"margin_{g}"] = min(margins) if margins else None
        out[f"violation_{g}"] = min(firsts) if firsts else None  # (t, agent)
    euler, omega = run["euler"], run["omega"]
    out["peak_tilt"] = float(np.abs(euler[:, :, :2]).max()) if euler.size else None
    out["peak_rate"] = float(np.abs(omega).max()) if omega.size else None
    out["tx_att_q2"] = agents[1].get("triggers_att") if len(agents) > 1 else None
    out["tx_p_q2"] = agents[1].get("triggers_p") if len(agents) > 1 else None
    tau, F = run["torque"], run["thrust"]
    out["effort_tau"] = float((tau**2).sum(axis=2).sum(axis=0).mean() * h) if tau.size else None
    out["effort_F"] = float((F**2).sum(axis=0).mean() * h) if F.size else None
    out["late_rows"] = int(late.sum())
    return out


def _fmt(x, spec=".3g") -> str:
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def _violation(v) -> str:
    return "held" if v is None else f"t = {v[0]:.3f} s {agent_label(v[1])}"


def _table(rows: dict[str, dict], titles: dict[str, str]) -> list[str]:
    head = ("| controller | status | max / RMS track err after 10 s [mm] | " + " | ".join(
        f"min margin {g} [{UNITS[g]}]" for g in GROUPS) + " | peak tilt [°] | peak rate [rad/s] | "
        "agent 1 (QUAV 2) torque tx | ∫‖τ‖² dt [N²m²s] | ∫F² dt [N²s] |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for name, m in rows.items():
        err = "–" if m["max_track_err"] is None else f"{m['max_track_err'] * 1e3:.2f} / {m['rms_track_err'] * 1e3:.2f}"
        margins = " | ".join(f"{_fmt(m[f'margin_{g}'])} ({_violation(m[f'violation_{g}'])})" for g in GROUPS)
        tilt = None if m["peak_tilt"] is None else math.degrees(m["peak_tilt"])
        lines.append(f"| {titles[name]} | {m['status']} | {err} | {margins} | {_fmt(tilt)} | {_fmt(m['peak_rate'])} | "
                     f"{_fmt(m['tx_att_q2'], 'd')} | {_fmt(m['effort_tau'])} | {_fmt(m['effort_F'])} |")
    return lines


def _findings(rows: dict[str, dict], titles: dict[str, str]) -> list[str]:
    """Sentences computed from the table: where each baseline beats AETM and where it breaks a bound."""
    ref = rows.get("paper_aetm")
    out = []
    for name in ("se3", "pid"):
        m = rows.get(name)
        if m is None or ref is None:
            continue
        said = [f"**{titles[name]}**: status {m['status']}" + (f" ({m['message']})" if m["message"] else "") + "."]
        if m["max_track_err"] is not None and ref["max_track_err"] is not None:
            ratio = m["max_track_err"] / ref["max_track_err"]
            said.append(f"Its worst tracking error after 10 s is {m['max_track_err'] * 1e3:.1f} mm, "
                        f"{ratio:.1f}× the paper's controller's {ref['max_track_err'] * 1e3:.1f} mm "
                        f"({'better' if ratio < 1 else 'worse'}).")
        broken = [f"{g} at {_violation(m[f'violation_{g}'])}" for g in GROUPS if m[f"violation_{g}"] is not None]
        said.append("It breaks the " + ", ".join(broken) + " constraint." if broken else
                    "It keeps every constraint (it does not know them: the margins are what its gains leave).")
        if m["tx_att_q2"] is not None and ref["tx_att_q2"] is not None:
            said.append(f"agent 1 (QUAV 2)'s torque loop transmits {m['tx_att_q2']} times against AETM's {ref['tx_att_q2']}.")
        if m["effort_tau"] is not None and ref["effort_tau"] is not None:
            said.append(f"Torque effort {m['effort_tau'] / ref['effort_tau']:.2g}×, thrust effort "
                        f"{m['effort_F'] / ref['effort_F']:.3g}× the paper's controller's.")
        out.append(" ".join(said))
    return out


def write_outputs(out: Path, experiments=CONTROLLERS) -> dict[str, dict]:
    """Read ``out/runs/<name>`` and write compare.md, compare.csv and compare_tracking.png."""
    titles = {e.name: e.title for e in experiments}
    runs = {e.name: RunData(out / "runs" / e.name) for e in experiments}
    rows = {name: metrics_of(run) for name, run in runs.items()}
    duration = max(m["sim_s"] for m in rows.values())
    md = ["# The paper's controller beside the baselines", "",
          f"The paper scenario ({duration:g} s, its disturbances and constraints, the paper's 1.4 kg airframe, "
          "MuJoCo RK4), each controller at its default gains. Worst agent per column; the margin's bracket is the "
          "first violation of that group. Computed from `runs/<name>/` by `quavmj compare`.", "",
          *_table(rows, titles), "", "## Findings", "", *(f"* {s}" for s in _findings(rows, titles)), ""]
    write_atomic(out / "compare.md", "\n".join(md))
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["controller", "agent", "quav", "status", "max_track_err_m", "rms_track_err_m", *(f"min_margin_{g}" for g in GROUPS),
                *(f"first_violation_{g}_s" for g in GROUPS), "triggers_p", "triggers_att"])
    for name, run in runs.items():
        for a in run.summary["agents"]:
            w.writerow([name, a["agent"], a["agent"] + 1, run.summary["status"], a["max_track_err"], a["rms_track_err"],
                        *(a["min_margin"][g] for g in GROUPS), *(a["first_violation_s"][g] for g in GROUPS),
                        a.get("triggers_p"), a.get("triggers_att")])
    write_atomic(out / "compare.csv", buf.getvalue())
    _figure(runs, titles, out / "compare_tracking.png")
    for run in runs.values():
        run.close()
    return rows


def _figure(runs: dict[str, RunData], titles: dict[str, str], path: Path) -> None:
    from matplotlib.figure import Figure


    fig = Figure(figsize=(9.0, 4.5))
    ax = fig.add_subplot(1, 1, 1)
    for name, run in runs.items():
        err = run.track_err()
        if err.size:
            ax.semilogy(run.t, np.maximum(err[:, 1], 1e-6), label=titles[name], lw=1.0)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("agent 1 (QUAV 2) tracking error ‖p − p_ref‖ [m]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    write_png_atomic(fig, path)


def compare(out_dir: str | Path, *, duration: float | None = None, workers: int = 2, force: bool = False,
            experiments=CONTROLLERS) -> dict[str, dict]:
    """Run the comparison into ``out_dir/runs`` (both cores by default) and write its outputs."""
    from quavmj.studies.paper.reproduce import run_set

    check_out_dir(out_dir, force)
    if duration is not None:
        experiments = tuple(Experiment(e.name, {**e.overrides, "duration": duration}, e.title) for e in experiments)
    for e in experiments:  # bad input before anything runs
        from quavmj.config.scenario import load_scenario

        load_scenario("paper", e.overrides)
    out = prepare_out_dir(out_dir, force)
    (out / "runs").mkdir(exist_ok=True)
    run_set(experiments, out / "runs", workers=workers, force=force)
    return write_outputs(out, experiments)


