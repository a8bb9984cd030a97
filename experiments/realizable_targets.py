"""The targets of issue 34, measured: the realizable variant beside the published design and SE(3).

    python experiments/realizable_targets.py [--duration 40] [--seeds 3] [--out results/realizable]

Writes ``targets.json`` (every run's verdict) and ``targets.md`` (the table of
docs/controllers/realizable.md) into ``--out``, atomically. Every number in that page comes from here.

Verdicts per run (the summary of ``quavmj.run``): **stable** = the run finished (no divergence);
**constraints** = no agent crossed any bound of the scenario (``constraints_held``); **tracking** =
the largest ``max_track_err`` over the agents after ``output.settle_s`` (10 s); **saturated** = the
fraction of steps on which a rotor was held at a limit (rotor airframes) or the wrench was clipped.
Deterministic cases (paper disturbances, no noise) are one run: a seed changes nothing in them;
the gust cases run ``--seeds`` seeds.
"""

from __future__ import annotations

import argparse
import json
import sys
from datetime import date
from pathlib import Path

import numpy as np

import quavmj
from quavmj.outputs.rundir.files import write_atomic

REAL = {"controller.variant": "realizable"}
ROT = {"airframe.model": "rotors"}
CF2 = {"airframe.model": "rotors", "airframe.preset": "cf2"}
# drone-models cf2x_L250 drag_matrix: linear body drag 0.0147, 0.0147, 0.0128 N/(m/s) (needed for wind)
CF2_DRAG = {"airframe.drag_lin": [0.0147, 0.0147, 0.0128]}
DRYDEN = {"disturbance": [{"kind": "dryden", "sigma": [0.5, 0.5, 0.5]}]}
RADIO = {"network.command_link": "radio"}
SE3 = {"controller": {"kind": "se3"}}


START, END = "<!-- targets:start -->", "<!-- targets:end -->"


def lat(s: float) -> dict:
    return {**RADIO, "network.commands.latency": s}


#: row -> [(column label, overrides, seeded)]
CASES = {
    "paper rotors, tau_m 20 ms": [("paper", {**ROT, "airframe.tau_m": 0.02}, False),
                                  ("realizable", {**REAL, **ROT, "airframe.tau_m": 0.02}, False)],
    "paper rotors, tau_m 50 ms": [("paper", {**ROT, "airframe.tau_m": 0.05}, False),
                                  ("realizable", {**REAL, **ROT, "airframe.tau_m": 0.05}, False)],
    "4 cf2, formation, calm": [("paper", {**CF2, "disturbance": []}, False),
                               ("realizable", {**REAL, **CF2, "disturbance": []}, False)],
    "4 cf2, formation, Dryden 0.5 m/s": [("realizable", {**REAL, **CF2, **CF2_DRAG, **DRYDEN}, True)],
    "4 cf2, hover": [("realizable", {**REAL, **CF2, "disturbance": []}, False)],
    "command latency 1 ms (ideal)": [("paper", lat(0.001), False), ("realizable", {**REAL, **lat(0.001)}, False)],
    "command latency 10 ms (ideal)": [("paper", lat(0.01), False), ("realizable", {**REAL, **lat(0.01)}, False)],
    "command latency 30 ms (ideal)": [("realizable", {**REAL, **lat(0.03)}, False), ("se3", {**SE3, **lat(0.03)}, False)],
    "rotor lag 65 ms (paper rotors)": [("realizable", {**REAL, **ROT, "airframe.tau_m": 0.065}, False),
                                       ("se3", {**SE3, **ROT, "airframe.tau_m": 0.065}, False)],
    "transmissions (paper scenario, ideal)": [("paper", {}, False), ("realizable", REAL, False)],
}


def verdict(summary: dict) -> dict:
    agents = summary["agents"]
    steps = max(summary["steps"], 1)
    sat = max((max(a.get("rotor_saturated_steps", [a["saturated_steps"]])) for a in agents), default=0)
    saved = {}
    for loop in ("p", "att"):
        rates = [a["events"][loop]["rate_vs_time_driven"] for a in agents if loop in a.get("events", {})]
        if rates:
            saved[loop] = float(1.0 - max(rates))  # the worst agent: the least saved
    return {
        "status": summary["status"], "message": summary["message"][:120],
        "stable": summary["status"] == "ok",
        "constraints": bool(summary["constraints_held"]),
        "first_violation_s": min((v for a in agents for v in a["first_violation_s"].values() if v is not None),
                                 default=None),
        "tracking_m": float(max(a["max_track_err"] for a in agents)),
        "rms_m": float(max(a["rms_track_err"] for a in agents)),
        "saturated_frac": float(sat / steps),
        "saved": saved,
        "sim_s": summary["sim_s"],
    }


def run_case(scenario: str, overrides: dict, seed: int | None, duration: float) -> dict:
    over = {**overrides, "duration": duration}
    if seed is not None:
        over["seed"] = seed
    sc = quavmj.load_scenario(scenario, over)
    run = quavmj.run(sc)
    return verdict(run.summary)


def cell(vs: list[dict]) -> str:
    if not all(v["stable"] for v in vs):
        bad = next(v for v in vs if not v["stable"])
        return f"diverged ({bad['message'][:60]})"
    held = sum(v["constraints"] for v in vs)
    if held == len(vs):
        cons = "held"
    else:
        first = min(v["first_violation_s"] if v["first_violation_s"] is not None else 1e9 for v in vs)
        cons = f"crossed ({len(vs) - held}/{len(vs)}, first at {first:.2f} s)"
    tr = max(v["tracking_m"] for v in vs)
    sat = max(v["saturated_frac"] for v in vs)
    out = f"stable; constraints {cons}"
    out += f"; max err {tr * 1000:.1f} mm; sat {sat * 100:.2f} %"
    saved = [v["saved"] for v in vs if v["saved"]]
    if saved:
        out += "; saved p {:.0f} %, att {:.0f} %".format(min(s.get("p", np.nan) for s in saved) * 100,
                                                         min(s.get("att", np.nan) for s in saved) * 100)
    if len(vs) > 1:
        out += f" ({len(vs)} seeds)"
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--out", default="results/realizable")
    ap.add_argument("--only", default=None, help="run only the rows whose name contains one of these (comma-separated)")
    ap.add_argument("--merge", nargs="+", default=None, help="no runs: merge these output directories into --out")
    ap.add_argument("--doc", default=None, help="also write the table between the targets markers of this page")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    if a.merge:
        for d in a.merge:  # a finished run's directory, or the JSON lines a run printed (a partial run)
            if Path(d).is_dir():
                part = json.loads((Path(d) / "targets.json").read_text())
                results.update(part["results"])
                continue
            rows: dict = {}
            for line in Path(d).read_text().splitlines():
                if line.startswith("{"):
                    v = json.loads(line)
                    rows.setdefault(v.pop("row"), {}).setdefault(v.pop("controller"), []).append(v)
            for row, cols in rows.items():
                results.setdefault(row, {}).update(cols)
        results = {row: results[row] for row in CASES if row in results}
    for row, cols in CASES.items():
        if a.merge or (a.only and not any(o in row for o in a.only.split(","))):
            continue
        results[row] = {}
        for label, over, seeded in cols:
            scenario = "hover" if "hover" in row else "paper"
            seeds = list(range(a.seeds)) if seeded else [None]
            vs = []
            for s in seeds:
                try:
                    vs.append(run_case(scenario, over, s, a.duration))
                except Exception as err:  # noqa: BLE001 - a rejected start is a result too
                    vs.append({"status": "rejected", "message": f"{type(err).__name__}: {err}"[:120], "stable": False})
                print(json.dumps({"row": row, "controller": label, "seed": s, **vs[-1]}), file=sys.stderr, flush=True)
            results[row][label] = vs
    lines = [f"| case ({a.duration:g} s) | controller | verdict |", "|---|---|---|"]
    for row, cols in results.items():
        for label, vs in cols.items():
            lines.append(f"| {row} | {label} | {cell(vs)} |")
    md = "\n".join(lines) + "\n"
    write_atomic(out / "targets.json", json.dumps({"duration_s": a.duration, "seeds": a.seeds, "results": results},
                                                  indent=1))
    write_atomic(out / "targets.md", md)
    if a.doc:
        page = Path(a.doc).read_text()
        head, _, rest = page.partition(START)
        _, _, tail = rest.partition(END)
        stamp = f"\n_{a.duration:g} s runs; generated by `python experiments/realizable_targets.py` on {date.today()}._\n\n"
        write_atomic(a.doc, head + START + stamp + md + END + tail)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
