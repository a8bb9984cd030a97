"""The paper's claims (section 4, Table 1) and the errata outcomes, each computed from run data.

Every number here comes from a run directory (``summary.json`` counts, ``timeseries.npz``
arrays) through :class:`quavmj.outputs.rundir.data.RunData`; nothing is typed in except the paper's own
published values (:data:`PAPER_TABLE1`) and the analytic bound of controllers/README.md §14.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from quavmj.outputs.labels import agent_label
from quavmj.outputs.rundir.data import GROUP_LABEL, GROUPS, RunData, window

__all__ = [
    "Claim", "PAPER_TABLE1", "METHODS", "RAMP_LAG_BOUND", "table1_rows", "paper_claims",
    "ErrataOutcome", "errata_outcome", "peak_est_err", "inter_event_times",
]

#: Table 1 of the paper: method -> (n, r) over 40 s at h = 1 ms (agent 1 (QUAV 2)'s torque).
PAPER_TABLE1 = {"time": (40000, 1.00), "fixed": (14595, 0.36), "aetm": (13419, 0.33)}
#: (key, label, run name) in the paper's row order.
METHODS = (("time", "Time-driven", "nominal_time"), ("fixed", "Fixed threshold", "nominal_fixed"),
           ("aetm", "AETM", "nominal_aetm"))
#: controllers/README.md §14 ramp-lag bound of the attitude TGESO after t_s: ḋ_max γ₂ / (γ₃ ε₀), with ḋ_max = 100·0.5 rad/s³.
RAMP_LAG_BOUND = 100.0 * 0.5 * 3.0 / (1.5 * 80.0)
#: Transmission loops: summary key, series key.
LOOPS = (("position", "triggers_p", "trigger_p"), ("attitude", "triggers_att", "trigger_att"))
SETTLE_S = 10.0  # the paper's figures show convergence within a few seconds; controllers/README.md §14 measures after 10 s
STRONG_SETTLE_S = 5.0


@dataclass(frozen=True)
class Claim:
    """One row of the report: what the paper says, what the runs measure, whether it holds."""

    key: str
    claim: str
    measured: str
    paper: str
    holds: bool | None  # None: not measurable in these runs
    note: str = ""

    @property
    def verdict(self) -> str:
        """The report's word for ``holds``: holds, does not hold, not measured."""
        return {True: "holds", False: "does not hold", None: "not measured"}[self.holds]


def _judged(run: RunData, needs_s: float, holds: bool) -> bool | None:
    """A verdict only when the run reaches the start ``needs_s`` of the window its value is measured
    over (None: "not measured"). A shortened run measures over its second half (``window``) and
    states that start, so its values are judged on what they show."""
    return holds if run.summary["sim_s"] > needs_s else None


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


# --------------------------------------------------------------------------------------------
# Table 1 (controllers/README.md §9 counting)


def table1_rows(runs: Mapping[str, RunData]) -> list[dict]:
    """Every method x agent x loop: n (transmissions), h, r = n / steps, and the paper's n, r
    on the row the paper reports (QUAV 2, attitude/torque loop)."""
    rows = []
    for key, label, name in METHODS:
        run = runs[name]
        steps, h = run.summary["steps"], run.h
        for a in run.summary["agents"]:
            for loop, skey, _ in LOOPS:
                n = a[skey]
                paper = PAPER_TABLE1[key] if (a["agent"] == 1 and loop == "attitude") else (None, None)
                rows.append({
                    "method": label, "agent": a["agent"], "quav": a["agent"] + 1, "loop": loop, "n": n, "h": h,
                    "r": n / steps if steps else float("nan"), "steps": steps,
                    "paper_n": paper[0], "paper_r": paper[1],
                })
    return rows


def inter_event_times(run: RunData, series_key: str) -> list[np.ndarray]:
    """Per agent, the intervals between consecutive transmissions (s) of the loop ``series_key``
    (``trigger_<loop>``) names, from its flags of every physics step (``transmit_<loop>``: exact
    whatever ``output.log_every``)."""
    trig = run["transmit_" + series_key.removeprefix("trigger_")]
    return [np.diff(np.flatnonzero(trig[:, i])) * run.h for i in range(trig.shape[1])]


# --------------------------------------------------------------------------------------------
# Observer metrics


def peak_est_err(run: RunData, loop: str, t0: float = 0.0, t1: float = 1.0) -> float:
    """max |D − D̂| over t in [t0, t1), agents and axes; ``loop`` is "p" or "att"."""
    t = run.t
    m = (t >= t0) & (t < t1)
    err = np.abs(run[f"dist_true_{loop}"][m] - run[f"dist_est_{loop}"][m])
    return float(err.max()) if err.size else float("nan")


def _rms_est_err(run: RunData, loop: str, t0: float) -> float:
    m = run.t >= t0
    err = run[f"dist_true_{loop}"][m] - run[f"dist_est_{loop}"][m]
    return float(np.sqrt(np.mean(err**2))) if err.size else float("nan")


def _saturation_time(run: RunData) -> float:
    """t_s: the first logged time at which ε_p reaches ε₀ (its final value); end of run if never."""
    eps = run["eps_p"][:, 0]
    reached = eps >= eps.max() * (1 - 1e-9)
    return float(run.t[int(np.argmax(reached))]) if reached.any() else float(run.t[-1])


# --------------------------------------------------------------------------------------------
# The claims


def _tracking(runs) -> Claim:
    run = runs["nominal_aetm"]
    late = window(run.t, SETTLE_S)
    t0 = float(run.t[late][0])
    mx = run.track_err()[late].max(axis=0)
    tm = runs["nominal_time"].track_err()[window(runs["nominal_time"].t, SETTLE_S)].max()
    per = ", ".join(f"{agent_label(i)} {1e3 * v:.2f} mm" for i, v in enumerate(mx))
    return Claim(
        "tracking", "The formation tracks the virtual leader with the prescribed offsets (Figs 3–8)",
        f"max ‖p_i − y_i^d‖ for t ≥ {t0:g} s (AETM): {per}",
        "qualitative (figures only)", _judged(run, t0, bool(mx.max() < 0.01)),
        f"criterion: < 1 cm for every agent (controllers/README.md §14). Time-driven: {1e3 * tm:.2f} mm "
        f"({'tighter' if tm < mx.max() else 'not tighter'} than AETM's {1e3 * mx.max():.2f} mm).",
    )


def _constraints(runs, flyable: list[str]) -> Claim:
    unit = {"p1": (1.0, "m"), "p2": (1.0, "m/s"), "att1": (180 / math.pi, "°"), "att2": (1.0, "rad/s")}
    nominal = runs["nominal_aetm"]
    worst: dict[str, tuple[float, str]] = {}
    for name in flyable:
        for g in GROUPS:
            m = float(runs[name].margin(g).min())
            if g not in worst or m < worst[g][0]:
                worst[g] = (m, name)
    nom = "; ".join(f"{GROUP_LABEL[g]} {nominal.margin(g).min() * unit[g][0]:.3g} {unit[g][1]}" for g in GROUPS)
    wst = "; ".join(f"{GROUP_LABEL[g]} {worst[g][0] * unit[g][0]:.3g} {unit[g][1]} ({worst[g][1]})" for g in GROUPS)
    return Claim(
        "constraints", "All state constraints hold (position, velocity, attitude, rate; Figs 5–11)",
        f"min margin, nominal AETM: {nom}. Worst over the {len(flyable)} flyable runs: {wst}",
        "qualitative (figures only)", all(v[0] > 0 for v in worst.values()),
        "margin = distance to the nearer bound, min over agents, axes and time; negative = violated",
    )


def _violation_text(run: RunData, who: str) -> str:
    fv = run.first_violation()
    if fv is None:
        return f"{who} keeps every constraint"
    m = float(run.margin(fv[2]).min())
    return (f"{who} crosses the {GROUP_LABEL[fv[2]]} constraint of {agent_label(fv[1])} at t = {fv[0]:.3f} s "
            f"(worst margin {m:.3g})")


def _peaking(runs) -> list[Claim]:
    out = []
    cold = {k: peak_est_err(runs[f"{k}_cold"], "p") for k in ("eso", "tgeso")}
    cold_att = {k: peak_est_err(runs[f"{k}_cold"], "att") for k in ("eso", "tgeso")}
    warm = {k: peak_est_err(runs[f"{k}_warm"], "p") for k in ("eso", "tgeso")}
    ratio = cold["eso"] / cold["tgeso"]
    out.append(Claim(
        "peaking_cold", "TGESO suppresses the ESO's initial peaking (Figs 12–15)",
        f"cold start, first-second peak of |D₁ − D̂₁|: ESO {cold['eso']:.4g} m/s², TGESO {cold['tgeso']:.4g} m/s² "
        f"(ratio {ratio:.3g}); attitude loop ESO {cold_att['eso']:.4g}, TGESO {cold_att['tgeso']:.4g} rad/s² "
        f"(ratio {cold_att['eso'] / cold_att['tgeso']:.3g})",
        "qualitative (ESO peaks, TGESO does not)", bool(ratio >= 10),
        "criterion: ratio ≥ 10 (controllers/README.md §14 expects > 100). Observers started from zero (controllers/README.md §5 'cold'). "
        + _violation_text(runs["eso_cold"], "the cold ESO's peaking") + "; "
        + _violation_text(runs["tgeso_cold"], "the cold TGESO"),
    ))
    wr = warm["eso"] / warm["tgeso"]
    out.append(Claim(
        "peaking_warm", "… from the measured initial state (warm start, the default)",
        f"warm start, first-second peak of |D₁ − D̂₁|: ESO {warm['eso']:.4g} m/s², TGESO {warm['tgeso']:.4g} m/s² "
        f"(ratio {wr:.3g}); ESO warm/cold peak {warm['eso'] / cold['eso']:.3g}",
        "—", bool(wr >= 10),
        "from a warm start there is no peaking for the TGESO to suppress: the advantage exists only "
        "with an initial state error (controllers/README.md §14)",
    ))
    ts = _saturation_time(runs["tgeso_warm"])
    t0 = ts + 1.0
    acc = {k: _rms_est_err(runs[f"{k}_warm"], "p", t0) for k in ("eso", "tgeso")}
    same = abs(acc["tgeso"] - acc["eso"]) <= 0.01 * max(acc["eso"], 1e-12)
    out.append(Claim(
        "accuracy", "TGESO also improves the accuracy of disturbance estimation",
        f"RMS |D₁ − D̂₁| for t ≥ {t0:.2f} s (t_s + 1 s, warm): ESO {acc['eso']:.4g}, TGESO {acc['tgeso']:.4g} m/s²",
        "qualitative", _judged(runs["tgeso_warm"], t0, bool(acc["tgeso"] < acc["eso"] and not same)),
        "after t_s the gains are equal, so the two observers coincide; any difference is transient"
        if same else "",
    ))
    return out


def _strong(runs) -> list[Claim]:
    out = []
    run = runs["strong_d2"]
    late = window(run.t, STRONG_SETTLE_S)
    t0 = float(run.t[late][0])
    err = np.abs(run["dist_true_att"][late] - run["dist_est_att"][late])
    mx = float(err.max()) if err.size else float("nan")
    trk = window(run.t, SETTLE_S)
    trk_max = float(run.track_err()[trk].max())
    out.append(Claim(
        "strong_d2", "Estimates track a strong (amplitude 100) disturbance (Figs 16–17): D₂ strong, D₁ nominal",
        f"status {run.status}; max |D₂ − D̂₂| for t ≥ {t0:g} s: {mx:.3f} rad/s² vs ramp-lag bound "
        f"{RAMP_LAG_BOUND:.3g} (ratio {mx / RAMP_LAG_BOUND:.2f}); max tracking error for t ≥ {float(run.t[trk][0]):g} s "
        f"{100 * trk_max:.2f} cm; constraints held: {run.summary['constraints_held']}",
        "qualitative ('good tracking performance')",
        _judged(run, t0, bool(run.status == "ok" and run.summary["constraints_held"]
                              and mx <= 1.1 * RAMP_LAG_BOUND)),
        "criterion: flown within all constraints and error ≤ 1.1 × ḋ_max γ₂/(γ₃ε₀) = 1.1 × 1.25",
    ))
    both = runs["strong_d1d2"]
    fv = both.first_violation()
    exit_ = (f"first crosses the {GROUP_LABEL[fv[2]]} constraint at t = {fv[0]:.3f} s {agent_label(fv[1])}" if fv
             else "never crosses a constraint")
    box = both.first_exit("p1")
    if box is not None:
        exit_ += f", leaves its position box at t = {box[0]:.3f} s {agent_label(box[1])}"
    div = f"; {both.summary['message']}" if both.status == "diverged" else ""
    flown = both.status == "ok" and both.summary["constraints_held"]
    out.append(Claim(
        "strong_d1d2", "… with D₁ and D₂ both strong",
        f"status {both.status}: {exit_}{div}",
        "qualitative ('good tracking performance')", bool(flown),
        "not flyable: rejecting 100 m/s² laterally needs ≈ 84° of tilt against the 30° constraint (controllers/README.md §14); "
        "a physical limit of the scenario, not of the observer",
    ))
    return out


def _transmissions(runs) -> list[Claim]:
    rows = table1_rows(runs)
    get = {(r["method"], r["agent"], r["loop"]): r for r in rows}
    a, f, t = (get[(m, 1, "attitude")] for m in ("AETM", "Fixed threshold", "Time-driven"))
    pairs = [(get[("AETM", i, lp)]["n"], get[("Fixed threshold", i, lp)]["n"])
             for i in range(runs["nominal_aetm"].summary["n_agents"]) for lp in ("position", "attitude")]
    fewer = sum(x < y for x, y in pairs)
    out = [Claim(
        "aetm_vs_fixed", "AETM transmits less than the fixed threshold (Table 1, Fig 19)",
        f"agent 1 (QUAV 2) torque loop: AETM n = {a['n']} (r = {_pct(a['r'])}), fixed n = {f['n']} (r = {_pct(f['r'])}), "
        f"time-driven n = {t['n']}; AETM < fixed in {fewer} of {len(pairs)} agent-loops",
        "AETM 13,419 (33 %), fixed 14,595 (36 %), time-driven 40,000",
        bool(a["n"] < f["n"]),
        "the ordering is the claim; the absolute rates depend on η, ρ and the trigger's units, which the paper "
        "does not give (controllers/README.md §14), and do not match its 33 % / 36 %",
    )]
    return out


def _zeno(runs) -> Claim:
    parts, mins, resolved = [], [], True
    for name, label in (("nominal_aetm", "AETM"), ("nominal_fixed", "fixed")):
        run = runs[name]
        dt = np.diff(run.t[:2])[0] if run.t.size > 1 else float("nan")
        resolved &= bool(abs(dt - run.h) < 1e-12)
        for loop, _, key in LOOPS:
            iv = np.concatenate(inter_event_times(run, key))
            m = float(iv.min()) if iv.size else float("nan")
            share = float(np.mean(iv <= run.h * 1.5)) if iv.size else float("nan")
            mins.append(m)
            parts.append(f"{label} {loop} {1e3 * m:.3g} ms ({_pct(share)} of intervals = h)")
    return Claim(
        "zeno", "No Zeno behaviour: inter-event intervals stay positive (Fig 19)",
        "minimum inter-event time: " + "; ".join(parts),
        "qualitative ('positive sampling intervals')",
        bool(resolved and min(mins) > 0) if resolved else None,
        "the trigger is evaluated only at the 1 ms samples, so the interval is ≥ h by construction; "
        "the share of 1-step intervals shows how bursty the transmissions are",
    )


def paper_claims(runs: Mapping[str, RunData]) -> list[Claim]:
    """Every claim of the paper's section 4, in the paper's order."""
    # The proposed controller (TGESO) in every flyable scenario; the ESO runs are comparators (peaking).
    flyable = [n for n in ("nominal_aetm", "nominal_fixed", "nominal_time", "tgeso_warm", "tgeso_cold",
                           "strong_d2") if n in runs]
    return [_tracking(runs), _constraints(runs, flyable), *_peaking(runs), *_strong(runs),
            *_transmissions(runs), _zeno(runs)]


# --------------------------------------------------------------------------------------------
# Errata


@dataclass(frozen=True)
class ErrataOutcome:
    """What one literal reading of the paper does in its run (the errata report): the status, a one-sentence
    outcome, and the times and late-window numbers [s, m, deg] behind it."""

    name: str
    reading: str
    status: str
    outcome: str  # one sentence: diverges at / violates / oscillates / works
    diverged_at: float | None
    first_violation: tuple[float, int, str] | None
    est_blowup_at: float | None
    late_max_err: float | None
    late_ptp: float | None
    late_max_tilt_deg: float | None
    message: str


def errata_outcome(run: RunData, reading: str, nominal: RunData | None = None, late_s: float = 10.0) -> ErrataOutcome:
    """What a literal reading does, in one sentence with its numbers (all from the run's files)."""
    if run.status == "rejected":
        return ErrataOutcome(run.name, reading, run.status, f"cannot start — {run.summary['message']}",
                             None, None, None, None, None, None, run.summary["message"])
    t = run.t
    fv = run.first_violation()
    err_p = np.abs(run["dist_true_p"] - run["dist_est_p"]).max(axis=(1, 2))
    err_a = np.abs(run["dist_true_att"] - run["dist_est_att"]).max(axis=(1, 2))
    blow = np.flatnonzero((err_p > 10) | (err_a > 10) | ~np.isfinite(err_p) | ~np.isfinite(err_a))
    est_blowup = float(t[blow[0]]) if blow.size else None
    diverged = run.status == "diverged"
    late_max = late_ptp = tilt = None
    if not diverged and t.size:
        late = t >= max(float(t[-1]) - late_s, 0.5 * float(t[-1]))
        e = (run["pos"] - run["ref_pos"])[late]
        late_max = float(np.linalg.norm(e, axis=2).max())
        late_ptp = float((e.max(axis=0) - e.min(axis=0)).max())
        tilt = float(np.degrees(np.abs(run["euler"][late][..., :2]).max()))
    viol = (f"violates the {GROUP_LABEL[fv[2]]} constraint {agent_label(fv[1])} at t = {fv[0]:.3f} s" if fv else "")
    if diverged:
        text = f"diverges at t = {run.summary['sim_s']:.3f} s"
        if est_blowup is not None:
            text += f" (disturbance-estimate error > 10 from t = {est_blowup:.3f} s)"
        if viol:
            text += f"; first {viol}"
    else:
        nom_ptp = None
        if nominal is not None and nominal.t.size:
            nl = nominal.t >= max(float(nominal.t[-1]) - late_s, 0.5 * float(nominal.t[-1]))
            en = (nominal["pos"] - nominal["ref_pos"])[nl]
            nom_ptp = float((en.max(axis=0) - en.min(axis=0)).max())
        oscill = late_ptp > 0.01 and (nom_ptp is None or late_ptp > 5 * nom_ptp)
        if run.summary["sim_s"] < 2 * late_s:
            text = (f"no divergence within {run.summary['sim_s']:g} s (too short to judge the steady state): "
                    f"late max tracking error {1e3 * late_max:.1f} mm, tilt up to {tilt:.1f}°")
        elif oscill:
            text = (f"oscillates: late tracking-error peak-to-peak {1e3 * late_ptp:.1f} mm "
                    f"(max error {1e3 * late_max:.1f} mm, tilt up to {tilt:.1f}°)")
        else:
            text = f"works: late max tracking error {1e3 * late_max:.2f} mm, tilt up to {tilt:.1f}°"
        if nom_ptp is not None:
            text += f"; nominal peak-to-peak {1e3 * nom_ptp:.2f} mm"
        if viol:
            text = f"{viol}; then {text}"
    return ErrataOutcome(run.name, reading, run.status, text, run.summary["sim_s"] if diverged else None, fv,
                         est_blowup, late_max, late_ptp, tilt, run.summary["message"])
