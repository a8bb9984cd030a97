"""Figures 3–19 of the paper, redrawn from run directories (matplotlib, Agg, PNG).

Each function takes :class:`quavmj.outputs.rundir.data.RunData` objects and writes one PNG whose name says
the paper figure. Constraint bounds are dashed black lines, as in the paper. The ``Figure``
objects are built without pyplot, so nothing here touches a global backend or a display.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np
from matplotlib.figure import Figure

from quavmj.outputs.labels import agent_label
from quavmj.outputs.rundir.data import RunData
from quavmj.outputs.rundir.files import write_png_atomic
from quavmj.studies.paper.claims import RAMP_LAG_BOUND, inter_event_times

__all__ = ["write_all", "FIGURES"]

#: The paper's colours for QUAV 1..4 (orange-red, light blue, purple, green); the leader is black.
AGENT_COLORS = ("#e8542a", "#3fa9f5", "#8e44ad", "#2ca02c")
AXES = ("x", "y", "z")
ANGLES = ("roll φ", "pitch θ", "yaw ψ")
RATES = ("p", "q", "r")
BOUND = {"color": "k", "ls": "--", "lw": 0.9}
DPI = 130


def _fig(rows: int, cols: int, w: float = 9.0, h: float = 7.0, **kw) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=(w, h), layout="constrained")
    axs = np.atleast_1d(fig.subplots(rows, cols, squeeze=False, **kw))
    return fig, axs


def _save(fig: Figure, path: Path) -> Path:
    return write_png_atomic(fig, path, dpi=DPI)


def _bounds(ax, t, lo, hi, label: str | None = "constraint bound") -> None:
    ax.plot(t, hi, **BOUND, label=label)
    ax.plot(t, lo, **BOUND)


def fig03(run: RunData, path: Path) -> Path:
    fig = Figure(figsize=(8, 7), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    ld = run["leader"]
    ax.plot(ld[:, 0], ld[:, 1], ld[:, 2], "k-", lw=1.5, label="virtual leader")
    pos = run["pos"]
    for i in range(pos.shape[1]):
        ax.plot(pos[:, i, 0], pos[:, i, 1], pos[:, i, 2], color=AGENT_COLORS[i % 4], lw=1.2, label=f"{agent_label(i)}")
        ax.scatter(*pos[0, i], color=AGENT_COLORS[i % 4], marker="o", s=12)
    ax.set(xlabel="x [m]", ylabel="y [m]", zlabel="z [m]", title="Fig. 3 — 3D formation trajectories (AETM)")
    ax.legend(loc="upper left")
    return _save(fig, path)


def fig04(run: RunData, path: Path) -> Path:
    fig, axs = _fig(1, 3, 13, 4.5)
    ld, pos = run["leader"], run["pos"]
    for ax, (a, b) in zip(axs[0], ((0, 2), (1, 2), (0, 1))):
        ax.plot(ld[:, a], ld[:, b], "k-", lw=1.5, label="virtual leader")
        for i in range(pos.shape[1]):
            ax.plot(pos[:, i, a], pos[:, i, b], color=AGENT_COLORS[i % 4], lw=1.1, label=f"{agent_label(i)}")
        ax.set(xlabel=f"{AXES[a]} [m]", ylabel=f"{AXES[b]} [m]", title=f"{AXES[a]}–{AXES[b]} view")
        ax.grid(alpha=0.3)
    axs[0, 0].legend(fontsize=8)
    fig.suptitle("Fig. 4 — 2D views of the formation trajectories (AETM)")
    return _save(fig, path)


def fig_tracking(run: RunData, agent: int, path: Path, number: int) -> Path:
    fig, axs = _fig(3, 1, 9, 7.5, sharex=True)
    t, pos, ref = run.t, run["pos"][:, agent], run["ref_pos"][:, agent]
    lo, hi = run["lo_p1"][:, agent], run["hi_p1"][:, agent]
    for a, ax in enumerate(axs[:, 0]):
        ax.plot(t, ref[:, a], "k-", lw=1.0, label="reference y₀ + χ")
        ax.plot(t, pos[:, a], color=AGENT_COLORS[agent % 4], lw=1.3, ls="-.", label=f"{agent_label(agent)}")
        _bounds(ax, t, lo[:, a], hi[:, a])
        ax.set_ylabel(f"{AXES[a]} [m]")
        ax.grid(alpha=0.3)
    fig.suptitle(f"Fig. {number} — position of {agent_label(agent)} under state constraints (AETM)")
    fig.legend(*axs[0, 0].get_legend_handles_labels(), loc="outside lower center", ncol=3, fontsize=9)
    axs[-1, 0].set_xlabel("t [s]")
    return _save(fig, path)


def _per_agent_state(run: RunData, key: str, group: str, labels, unit: str, title: str, path: Path,
                     scale: float = 1.0, ref: np.ndarray | None = None) -> Path:
    fig, axs = _fig(3, 1, 9, 7.5, sharex=True)
    t, x = run.t, run[key] * scale
    lo, hi = run[f"lo_{group}"][:, 0] * scale, run[f"hi_{group}"][:, 0] * scale
    for a, ax in enumerate(axs[:, 0]):
        if ref is not None:
            ax.plot(t, ref[:, a] * scale, color="0.4", lw=1.0, ls=":", label="leader")
        for i in range(x.shape[1]):
            ax.plot(t, x[:, i, a], color=AGENT_COLORS[i % 4], lw=1.0, label=f"{agent_label(i)}")
        _bounds(ax, t, lo[:, a], hi[:, a])
        ax.set_ylabel(f"{labels[a]} [{unit}]")
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.legend(*axs[0, 0].get_legend_handles_labels(), loc="outside lower center", ncol=6, fontsize=9)
    axs[-1, 0].set_xlabel("t [s]")
    return _save(fig, path)


def fig_estimation(runs: Mapping[str, RunData], agent: int, path: Path, number: int, t_max: float = 4.0) -> Path:
    """ESO vs TGESO estimate errors |D − D̂| for one agent: rows = axes, cols = loop x start."""
    fig, axs = _fig(3, 4, 15, 8, sharex=True)
    cols = (("p", "cold", "D₁ [m/s²]"), ("p", "warm", "D₁ [m/s²]"),
            ("att", "cold", "D₂ [rad/s²]"), ("att", "warm", "D₂ [rad/s²]"))
    for c, (loop, init, unit) in enumerate(cols):
        for obs, color in (("eso", "tab:blue"), ("tgeso", "tab:red")):
            run = runs[f"{obs}_{init}"]
            m = run.t <= t_max
            err = (run[f"dist_true_{loop}"] - run[f"dist_est_{loop}"])[m, agent]
            for a in range(3):
                axs[a, c].plot(run.t[m], err[:, a], color=color, lw=1.0,
                               label="ESO (ε ≡ 80)" if obs == "eso" else "TGESO")
        for a in range(3):
            ax = axs[a, c]
            lo, hi = ax.get_ylim()
            if max(abs(lo), abs(hi)) > 50:  # the peaking panels span decades
                ax.set_yscale("symlog", linthresh=1.0)
            ax.grid(alpha=0.3)
            ax.set_ylabel(f"{AXES[a]}: D − D̂, {unit}")
        axs[0, c].set_title(f"{'position' if loop == 'p' else 'attitude'} loop, {init} start")
        axs[-1, c].set_xlabel("t [s]")
    axs[0, 0].legend(fontsize=8)
    fig.suptitle(f"Fig. {number} — disturbance estimation error, ESO vs TGESO, {agent_label(agent)} "
                 f"(first {t_max:g} s; symlog where it peaks; after t_s ≈ 2 s the two coincide)")
    return _save(fig, path)


def fig16(run: RunData, path: Path, agent: int = 0) -> Path:
    fig, axs = _fig(3, 2, 13, 7.5, sharex=True)
    t = run.t
    for c, (loop, unit, name) in enumerate((("p", "m/s²", "D₁ (nominal)"), ("att", "rad/s²", "D₂ (strong, ×100)"))):
        d, e = run[f"dist_true_{loop}"][:, agent], run[f"dist_est_{loop}"][:, agent]
        for a in range(3):
            ax = axs[a, c]
            ax.plot(t, d[:, a], "k-", lw=1.2, label="true")
            ax.plot(t, e[:, a], color="tab:red", lw=1.0, ls="--", label="TGESO estimate")
            ax.set_ylabel(f"{name} {AXES[a]} [{unit}]")
            ax.grid(alpha=0.3)
        axs[-1, c].set_xlabel("t [s]")
    axs[0, 0].legend(fontsize=8)
    fig.suptitle(f"Fig. 16 — TGESO under the strong attitude disturbance, {agent_label(agent)} ({run.status})")
    return _save(fig, path)


def fig17(strong: RunData, both: RunData, path: Path) -> Path:
    fig, axs = _fig(2, 1, 10, 7.5)
    ax = axs[0, 0]
    err = np.abs(strong["dist_true_att"] - strong["dist_est_att"]).max(axis=2)
    for i in range(err.shape[1]):
        ax.plot(strong.t, err[:, i], color=AGENT_COLORS[i % 4], lw=1.0, label=f"{agent_label(i)}")
    ax.axhline(RAMP_LAG_BOUND, **BOUND, label=f"ramp-lag bound ḋγ₂/(γ₃ε₀) = {RAMP_LAG_BOUND:.3g}")
    ax.set_yscale("log")
    ax.set(xlabel="t [s]", ylabel="max axis |D₂ − D̂₂| [rad/s²]",
           title="strong D₂ alone (with nominal D₁): attitude estimate error")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=3)
    ax = axs[1, 0]
    t = both.t
    d, e = both["dist_true_p"][:, 0], both["dist_est_p"][:, 0]
    for a in range(3):
        ax.plot(t, d[:, a], color=f"C{a}", lw=1.2, label=f"D₁ {AXES[a]} true")
        ax.plot(t, e[:, a], color=f"C{a}", lw=1.0, ls="--", label=f"D̂₁ {AXES[a]}")
    for group, what, ls in (("p2", "velocity", ":"), ("p1", "position box", "-.")):
        ex = both.first_exit(group)
        if ex is not None:
            ax.axvline(ex[0], color="k", ls=ls, lw=1.0, label=f"leaves its {what}, t = {ex[0]:.2f} s {agent_label(ex[1])}")
    ax.set(xlabel="t [s]", ylabel="D₁ of agent 0 (QUAV 1) [m/s²]",
           title=f"strong D₁ and D₂: not flyable ({both.status}{': ' + both.summary['message'] if both.summary['message'] else ''})")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=4)
    fig.suptitle("Fig. 17 — estimation under strong disturbances")
    return _save(fig, path)


def fig18(runs: Mapping[str, RunData], path: Path, agent: int = 1) -> Path:
    """Left: the whole run (y range set by t ≥ 1 s; the first-second transient is clipped).
    Right: a 1 s window in the middle of the run, where the held (staircase) torques show."""
    fig, axs = _fig(3, 2, 14, 7.5, sharex="col", width_ratios=(2, 1))
    t_end = float(runs["nominal_time"].t[-1])
    z0 = 0.5 * t_end
    z1 = min(z0 + 1.0, t_end)
    lim = np.zeros(3)
    for name, label, color, lw in (("nominal_time", "time-driven", "k", 1.6), ("nominal_aetm", "AETM", "tab:red", 1.0),
                                   ("nominal_fixed", "fixed threshold", "tab:blue", 0.8)):
        run = runs[name]
        tau = run["torque"][:, agent]
        late = run.t >= min(1.0, 0.5 * t_end)
        lim = np.maximum(lim, np.abs(tau[late]).max(axis=0))
        zoom = (run.t >= z0) & (run.t <= z1)
        for a in range(3):
            axs[a, 0].plot(run.t, tau[:, a], color=color, lw=lw, label=label, zorder=3 if color == "k" else 2)
            axs[a, 1].plot(run.t[zoom], tau[zoom, a], color=color, lw=lw, label=label, drawstyle="steps-post")
    for a in range(3):
        axs[a, 0].set_ylim(-1.1 * lim[a], 1.1 * lim[a])
        axs[a, 0].set_ylabel(f"τ_{AXES[a]} [N·m]")
        for c in range(2):
            axs[a, c].grid(alpha=0.3)
    axs[0, 0].legend(fontsize=8, ncol=3, loc="upper right")
    axs[0, 0].set_title("whole run (first-second transient clipped)")
    axs[0, 1].set_title(f"zoom {z0:g}–{z1:g} s (held values)")
    axs[-1, 0].set_xlabel("t [s]")
    axs[-1, 1].set_xlabel("t [s]")
    fig.suptitle(f"Fig. 18 — torque of {agent_label(agent)}: time-driven vs AETM vs fixed threshold")
    return _save(fig, path)


def fig19(runs: Mapping[str, RunData], path: Path, agent: int = 1) -> Path:
    fig, axs = _fig(2, 2, 13, 8)
    for c, (name, label) in enumerate((("nominal_aetm", "(a) AETM"), ("nominal_fixed", "(b) fixed threshold"))):
        run = runs[name]
        ax = axs[0, c]
        for key, loop, color in (("trigger_att", "attitude", "tab:red"), ("trigger_p", "position", "tab:blue")):
            iv = inter_event_times(run, key)[agent]
            te = run.t[run[key][:, agent]][1:]
            ax.scatter(te, iv * 1e3, s=3, color=color, label=f"{loop} loop ({iv.size + 1} events)")
        ax.set_yscale("log")
        ax.set(xlabel="t [s]", ylabel="inter-event interval [ms]", title=f"{label}: {agent_label(agent)}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, markerscale=3)
        ax = axs[1, c]
        for i in range(run["count_att"].shape[1]):
            ax.plot(run.t, run["count_att"][:, i], color=AGENT_COLORS[i % 4], lw=1.2, label=f"{agent_label(i)} attitude")
            ax.plot(run.t, run["count_p"][:, i], color=AGENT_COLORS[i % 4], lw=1.0, ls="--", label=f"{agent_label(i)} position")
        ax.plot(run.t, np.arange(run.t.size) + 1, "k:", lw=0.8, label="time-driven")
        ax.set(xlabel="t [s]", ylabel="cumulative transmissions", title=f"{label}: trigger counts")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    fig.suptitle("Fig. 19 — inter-event intervals and trigger counts")
    return _save(fig, path)


TRIGGER_RUNS = (("nominal_aetm", "AETM"), ("nominal_fixed", "fixed threshold"), ("nominal_time", "time-driven"))


def fig20(runs: Mapping[str, RunData], path: Path, window: float = 2.0) -> Path:
    """Trigger raster (not a paper figure): every transmission of every agent and loop over the
    first ``window`` seconds, one panel per trigger mechanism."""
    fig, axs = _fig(3, 1, 12, 9, sharex=True)
    for ax, (name, label) in zip(axs.ravel(), TRIGGER_RUNS):
        run = runs[name]
        keep = run.t < window
        rows, colors, ticks = [], [], []
        for i in range(run["trigger_att"].shape[1]):
            for key, loop in (("trigger_p", "p"), ("trigger_att", "Θ")):
                rows.append(run.t[keep][run[key][keep, i]])
                colors.append(AGENT_COLORS[i % 4])
                ticks.append(f"{agent_label(i)} u_{loop}")
        ax.eventplot(rows, colors=colors, linelengths=0.8, linewidths=0.4)
        ax.set_yticks(range(len(ticks)), ticks, fontsize=7)
        total = sum(int(run[k].sum()) for k in ("trigger_p", "trigger_att"))
        ax.set(title=f"{label}: {total} transmissions in the whole run")
    axs.ravel()[-1].set(xlabel="t [s]")
    fig.suptitle(f"Trigger raster — every transmission, first {window:g} s")
    return _save(fig, path)


def fig21(runs: Mapping[str, RunData], path: Path) -> Path:
    """Histograms of the inter-event times (not a paper figure), all agents pooled, per loop and
    trigger mechanism, on logarithmic bins from one physics step."""
    fig, axs = _fig(1, 2, 12, 4.5)
    for ax, (key, loop) in zip(axs.ravel(), (("trigger_p", "position loop u_p"), ("trigger_att", "attitude loop u_Θ"))):
        pooled = {name: np.concatenate(inter_event_times(runs[name], key)) for name, _ in TRIGGER_RUNS}
        h = float(np.diff(runs["nominal_aetm"].t[:2])[0])
        top = max(float(v.max()) for v in pooled.values() if v.size)
        # intervals are whole physics steps: bin edges half-way between steps, about log-spaced
        bins = (np.unique(np.round(np.geomspace(1.0, top / h + 1.0, 40))) - 0.5) * h
        for (name, label), color in zip(TRIGGER_RUNS, ("tab:red", "tab:blue", "k")):
            iv = pooled[name]
            ax.hist(iv, bins=bins, histtype="step", color=color, lw=1.2,
                    label=f"{label} ({iv.size} intervals, min {iv.min() * 1e3:.0f} ms)" if iv.size else label)
        ax.set(xscale="log", yscale="log", xlabel="inter-event time [s]", ylabel="count", title=loop)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Inter-event times under the three trigger mechanisms")
    return _save(fig, path)


FIGURES = (
    "fig03_formation_3d.png", "fig04_formation_2d.png",
    *(f"fig{5 + i:02d}_tracking_quav{i + 1}.png" for i in range(4)),
    "fig09_attitude.png", "fig10_velocity.png", "fig11_rates.png",
    *(f"fig{12 + i:02d}_estimation_quav{i + 1}.png" for i in range(4)),
    "fig16_strong_estimation.png", "fig17_strong_estimation_error.png",
    "fig18_torque_quav2.png", "fig19_triggers.png",
    "fig20_trigger_raster.png", "fig21_inter_event_histogram.png",
)


def write_all(runs: Mapping[str, RunData], out: Path) -> list[Path]:
    """Every figure of :data:`FIGURES` into ``out``; returns the paths in that order."""
    out.mkdir(parents=True, exist_ok=True)
    nom = runs["nominal_aetm"]
    n = nom["pos"].shape[1]
    paths = [fig03(nom, out / FIGURES[0]), fig04(nom, out / FIGURES[1])]
    paths += [fig_tracking(nom, i, out / FIGURES[2 + i], 5 + i) for i in range(min(n, 4))]
    paths.append(_per_agent_state(nom, "euler", "att1", ANGLES, "°", "Fig. 9 — attitude angles under state constraints",
                                  out / FIGURES[6], scale=180 / np.pi))
    paths.append(_per_agent_state(nom, "vel", "p2", [f"v_{a}" for a in AXES], "m/s",
                                  "Fig. 10 — velocity under state constraints", out / FIGURES[7], ref=nom["leader_vel"]))
    paths.append(_per_agent_state(nom, "omega", "att2", RATES, "rad/s", "Fig. 11 — body rates under state constraints",
                                  out / FIGURES[8]))
    paths += [fig_estimation(runs, i, out / FIGURES[9 + i], 12 + i) for i in range(min(n, 4))]
    paths.append(fig16(runs["strong_d2"], out / FIGURES[13]))
    paths.append(fig17(runs["strong_d2"], runs["strong_d1d2"], out / FIGURES[14]))
    paths.append(fig18(runs, out / FIGURES[15]))
    paths.append(fig19(runs, out / FIGURES[16]))
    paths.append(fig20(runs, out / FIGURES[17]))
    paths.append(fig21(runs, out / FIGURES[18]))
    return paths
