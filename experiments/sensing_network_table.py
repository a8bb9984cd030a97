"""The table of docs/sensing-network.md: the paper scenario under latency, loss, bursts and
mocap noise, with AETM, fixed-threshold and time-driven triggering.

    python experiments/sensing_network_table.py [DURATION_S] > table.md

Prints one JSON line per run on stderr and the Markdown table on stdout (45 runs of 40 s: about
3 minutes of stepping on a 2-core machine, plus compilation).
"""

from __future__ import annotations

import json
import sys

import numpy as np

import quavmj

TRIGGERS = ("aetm", "fixed", "time")


def both(**kv) -> dict:
    """The same link setting on the neighbour channel and on a radio command link."""
    out = {"network.enabled": True, "network.command_link": "radio"}
    for ch in ("neighbours", "commands"):
        out.update({f"network.{ch}.{k}": v for k, v in kv.items()})
    return out


def one(ch: str, **kv) -> dict:
    out = {"network.enabled": True} if ch == "neighbours" else {"network.command_link": "radio"}
    out.update({f"network.{ch}.{k}": v for k, v in kv.items()})
    return out


LOSS = {"loss.kind": "bernoulli"}
CASES = {
    "ideal (paper run)": {},
    "latency 5 ms, both channels": both(latency=0.005),
    "latency 20 ms, both channels": both(latency=0.020),
    "latency 50 ms, both channels": both(latency=0.050),
    "latency 20 ms, neighbours only": one("neighbours", latency=0.02),
    "latency 50 ms, neighbours only": one("neighbours", latency=0.05),
    "latency 5 ms, commands only": one("commands", latency=0.005),
    "latency 10 ms, commands only": one("commands", latency=0.01),
    "latency 20 ms, commands only": one("commands", latency=0.02),
    "loss 5 % (Bernoulli), both": both(**LOSS, **{"loss.p": 0.05}),
    "loss 20 % (Bernoulli), both": both(**LOSS, **{"loss.p": 0.20}),
    "bursts: Gilbert–Elliott p_gb 0.01, p_bg 0.2 (4.8 %, mean burst 5), both":
        both(**{"loss.kind": "gilbert_elliott", "loss.p_gb": 0.01, "loss.p_bg": 0.2}),
    "mocap σ_p 1 mm + σ_att 0.5°": {"sensors.enabled": True, "sensors.mocap.sigma_pos": 0.001,
                                     "sensors.mocap.sigma_att": float(np.radians(0.5))},
    "mocap σ_p 1 mm": {"sensors.enabled": True, "sensors.mocap.sigma_pos": 0.001},
    "mocap σ_att 0.5°": {"sensors.enabled": True, "sensors.mocap.sigma_att": float(np.radians(0.5))},
}


def measure(overrides: dict, trigger: str, duration: float) -> dict:
    s = quavmj.run("paper", overrides={"duration": duration, "controller.trigger": trigger, **overrides}).summary
    ag = s["agents"]
    rms = [a["rms_track_err"] for a in ag if a["rms_track_err"] is not None]
    firsts = [(t, g) for a in ag for g, t in a["first_violation_s"].items() if t is not None]
    ev = [a["events"] for a in ag]
    return {"status": s["status"], "t_end": s["sim_s"], "rms": max(rms) if rms else None,
            "att1_margin": min(a["min_margin"]["att1"] for a in ag), "first_violation": min(firsts) if firsts else None,
            **{f"{w}_{loop}": sum(e[loop][key] for e in ev) for loop in ("p", "att")
               for w, key in (("tx", "transmissions"), ("dl", "delivered"))}}


def table(results: dict) -> str:
    def st(r):
        return "ok" if r["status"] == "ok" else f"div. {r['t_end']:.2f} s"

    def mm(x):
        return "—" if x is None else f"{x * 1e3:.1f}"

    lines = ["| condition | status AETM / fixed / time | worst RMS error after 10 s [mm] AETM / fixed / time | "
             "min att1 margin [rad] (AETM) | first violation (AETM) | u_Θ sent AETM / fixed / time | "
             "u_Θ delivered AETM / fixed / time | u_p sent / delivered (AETM) |", "|---|---|---|---:|---|---|---|---|"]
    for name, by in results.items():
        a, f, t = (by[x] for x in TRIGGERS)
        fv = "—" if a["first_violation"] is None else f"{a['first_violation'][1]} at {a['first_violation'][0]:.3f} s"
        lines.append(f"| {name} | {st(a)} / {st(f)} / {st(t)} | {mm(a['rms'])} / {mm(f['rms'])} / {mm(t['rms'])} | "
                     f"{a['att1_margin']:.4f} | {fv} | {a['tx_att']} / {f['tx_att']} / {t['tx_att']} | "
                     f"{a['dl_att']} / {f['dl_att']} / {t['dl_att']} | {a['tx_p']} / {a['dl_p']} |")
    return "\n".join(lines)


def main(duration: float = 40.0) -> None:
    results = {}
    for name, overrides in CASES.items():
        results[name] = {}
        for trigger in TRIGGERS:
            results[name][trigger] = row = measure(overrides, trigger, duration)
            print(json.dumps({"case": name, "trigger": trigger, **row}), file=sys.stderr, flush=True)
    print(table(results))


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 40.0)
