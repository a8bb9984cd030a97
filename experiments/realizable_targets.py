"""The targets of issue 34, measured: the realizable variant beside the published design and SE(3).

    python experiments/realizable_targets.py [--duration 40] [--seeds 10] [--out results/realizable] [--doc PAGE]

Writes ``targets.json`` (every run's verdicts) and ``targets.md`` (the table of
docs/controllers/realizable.md) into ``--out``, atomically. Every number in that page comes from here.

The protocol is the robustness atlas's (experiments/robustness.toml, quavmj/studies/robustness/):
seed j draws the paper disturbances' phases from ``default_rng([sample_seed, j])`` and sets the
scenario seed (gusts), the same world for every controller (``cells.cell_overrides``); a case with
its own ``disturbance`` list (calm, Dryden) keeps it and takes only the seed, and a case without any
random input (calm) is one run. Each run gets the atlas's three verdicts
(``verdicts.verdicts`` on ``metrics.run_metrics``, tracking tolerance 2 cm, the issue's): **constraints**
(no bound crossed, not diverged), **tracking** (worst agent's largest error after ``output.settle_s``
= 10 s at most 2 cm; the 5 s hover is judged from t = 0), **stability** (not diverged). A cell gives
how many seeds held each, the worst error, the first crossing and the saturated fraction of steps
(a rotor at a limit, or the wrench clipped), and the transmissions saved vs time-driven on each loop
(the worst agent, the worst seed).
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
from quavmj.studies.robustness.cells import Cell, cell_overrides
from quavmj.studies.robustness.metrics import run_metrics
from quavmj.studies.robustness.spec import load_study
from quavmj.studies.robustness.verdicts import VERDICTS, first_crossing, verdicts

STUDY = Path(__file__).with_name("robustness.toml")
TRACKING_TOL = 0.02  # m, the "tracking <= 2 cm"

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
PAPER_PHASES = {"disturbance": [{"kind": "paper"}]}  # the published sinusoids, zero phases (deterministic)
CMD_LAG = "airframe.command_lag"

#: row -> [(column label, overrides, seeded)]; seeded: the atlas's seeds (phases, scenario seed)
CASES = {
    "paper rotors, tau_m 20 ms": [("paper", {**ROT, "airframe.tau_m": 0.02}, True),
                                  ("realizable", {**REAL, **ROT, "airframe.tau_m": 0.02}, True)],
    "paper rotors, tau_m 50 ms": [("paper", {**ROT, "airframe.tau_m": 0.05}, True),
                                  ("realizable", {**REAL, **ROT, "airframe.tau_m": 0.05}, True)],
    "4 cf2, formation, calm": [("paper", {**CF2, "disturbance": []}, False),
                               ("realizable", {**REAL, **CF2, "disturbance": []}, False)],
    "4 cf2, formation, Dryden 0.5 m/s": [("realizable", {**REAL, **CF2, **CF2_DRAG, **DRYDEN}, True)],
    "4 cf2, hover, paper disturbances": [("realizable", {**REAL, **CF2, **PAPER_PHASES}, False)],
    "command latency 10 ms (ideal)": [("paper", lat(0.01), True), ("realizable", {**REAL, **lat(0.01)}, True)],
    "command latency 30 ms (ideal)": [("realizable", {**REAL, **lat(0.03)}, True), ("se3", {**SE3, **lat(0.03)}, True)],
    "command lag 10 ms (ideal)": [("paper", {CMD_LAG: 0.01}, True), ("realizable", {**REAL, CMD_LAG: 0.01}, True)],
    "command lag 65 ms (ideal)": [("realizable", {**REAL, CMD_LAG: 0.065}, True), ("se3", {**SE3, CMD_LAG: 0.065}, True)],
    "rotor lag 65 ms (paper rotors)": [("realizable", {**REAL, **ROT, "airframe.tau_m": 0.065}, True),
                                       ("se3", {**SE3, **ROT, "airframe.tau_m": 0.065}, True)],
    "transmissions (paper scenario, ideal)": [("paper", PAPER_PHASES, False), ("realizable", {**REAL, **PAPER_PHASES}, False)],
}


def verdict(summary: dict) -> dict:
    """One run: the atlas's verdicts and the quantities the table shows."""
    agents = summary["agents"]
    steps = max(summary["steps"], 1)
    row = {"status": summary["status"], **run_metrics(summary)}
    sat = max((max(a.get("rotor_saturated_steps") or [a["saturated_steps"]]) for a in agents), default=0)
    saved = {}
    for loop in ("p", "att"):
        rates = [a["events"][loop]["rate_vs_time_driven"] for a in agents if loop in a.get("events", {})]
        if rates:
            saved[loop] = float(1.0 - max(rates))  # the worst agent: the least saved
    cross = first_crossing(row)
    return {"status": summary["status"], "message": summary["message"][:120],
            **verdicts(row, TRACKING_TOL), "crossed": cross, "tracking_m": row["max_err"],
            "saturated_frac": float(sat / steps), "saved": saved, "sim_s": summary["sim_s"]}


def overrides(spec, over: dict, seed: int | None, duration: float, hover: bool) -> dict:
    """The run's flat overrides: the atlas's seeded world (cell_overrides), then the case's keys."""
    base = cell_overrides(spec, Cell("targets", spec.controllers[0].name, (), 0 if seed is None else seed))
    base = {k: v for k, v in base.items() if not k.startswith("controller")}  # the case names its controller
    base.update({"duration": duration})
    if hover:  # the hover scenario's own 5 s, judged from the start
        base.update({"duration": 5.0, "output.settle_s": 0.0})
    if seed is None:
        base.pop("seed", None)
    if "disturbance" in over:  # the case's own disturbance (calm, Dryden): only the seed is taken
        base.pop("disturbance", None)
    return {**base, **over}


def run_case(spec, scenario: str, over: dict, seed: int | None, duration: float) -> dict:
    sc = quavmj.load_scenario(scenario, overrides(spec, over, seed, duration, scenario == "hover"))
    return verdict(quavmj.run(sc).summary)


def cell(vs: list[dict]) -> str:
    ran = [v for v in vs if v.get("holds_stability") is not None]
    if not ran:
        return f"rejected ({vs[0]['message'][:60]})"
    n = len(ran)
    held = {k: sum(bool(v[k]) for v in ran) for k in VERDICTS}
    out = (f"constraints {held['holds_constraints']}/{n}, tracking {held['holds_tracking']}/{n}, "
           f"stable {held['holds_stability']}/{n}")
    crossed = [v["crossed"] for v in ran if v["crossed"]]
    if crossed:
        g, t = min(crossed, key=lambda c: c[1])
        out += f"; first crossing {g} at {t:.2f} s"
    stable = [v for v in ran if v["holds_stability"] and v["tracking_m"] is not None]
    if stable:
        out += f"; max err {max(v['tracking_m'] for v in stable) * 1000:.1f} mm"
        out += f"; sat {max(v['saturated_frac'] for v in stable) * 100:.2f} %"
    saved = [v["saved"] for v in stable if v["saved"]]
    if saved:
        out += "; saved p {:.0f} %, att {:.0f} %".format(min(x.get("p", np.nan) for x in saved) * 100,
                                                         min(x.get("att", np.nan) for x in saved) * 100)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--out", default="results/realizable")
    ap.add_argument("--only", default=None, help="run only the rows whose name contains one of these (comma-separated)")
    ap.add_argument("--merge", nargs="+", default=None, help="no runs: merge these output directories into --out")
    ap.add_argument("--doc", default=None, help="also write the table between the targets markers of this page")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    spec = load_study(STUDY)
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
            seeds = list(range(a.seeds)) if seeded else [None]  # a case without random input: one run
            vs = []
            for s in seeds:
                try:
                    vs.append(run_case(spec, scenario, over, s, a.duration))
                except Exception as err:  # noqa: BLE001 - a rejected start is a result too
                    vs.append({"status": "rejected", "message": f"{type(err).__name__}: {err}"[:120], "stable": False})
                print(json.dumps({"row": row, "controller": label, "seed": s, **vs[-1]}), file=sys.stderr, flush=True)
            results[row][label] = vs
    lines = [f"| case ({a.duration:g} s; hover 5 s) | controller | seeds | verdicts (seeds holding) |", "|---|---|---|---|"]
    for row, cols in results.items():
        for label, vs in cols.items():
            lines.append(f"| {row} | {label} | {len(vs)} | {cell(vs)} |")
    md = "\n".join(lines) + "\n"
    write_atomic(out / "targets.json", json.dumps({"duration_s": a.duration, "seeds": a.seeds, "results": results},
                                                  indent=1))
    write_atomic(out / "targets.md", md)
    if a.doc:
        page = Path(a.doc).read_text()
        head, _, rest = page.partition(START)
        _, _, tail = rest.partition(END)
        stamp = (f"\n_{a.duration:g} s runs, {a.seeds} seeds (the atlas's phases), tracking tolerance "
                 f"{TRACKING_TOL * 100:g} cm; generated by `python experiments/realizable_targets.py` on {date.today()}._\n\n")
        write_atomic(a.doc, head + START + stamp + md + END + tail)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
