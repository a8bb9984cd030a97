"""Markdown table of two ``quavmj bench --cold --json`` reports, old against new (docs/performance.md).

``python cold_table.py OLD.json NEW.json``: per case, the run's compile seconds (wall) and the
process's CPU seconds of each, the generated loop's share, and the load average before the case.
"""

from __future__ import annotations

import json
import sys


def _loop(row: dict, key: str) -> float:
    return dict(row.get(key, [])).get("<generated step loop>", 0.0)


def table(old: dict, new: dict) -> str:
    lines = ["| case | before: compile s (wall) | CPU s | loop CPU s | after: compile s (wall) | CPU s | loop CPU s "
             "| load before / after |", "|---|---:|---:|---:|---:|---:|---:|---|"]
    news = {r["case"]: r for r in new["cases"]}
    for o in old["cases"]:
        n = news.get(o["case"])
        if n is None:
            continue
        cells = []
        for r in (o, n):
            cells += [f"{r['compile_s']:.1f}", f"{r.get('numba_cpu_s', float('nan')):.1f}", f"{_loop(r, 'top_cpu'):.1f}"]
        load = f"{o['load_before'].split()[0]} / {n['load_before'].split()[0]}"
        lines.append(f"| {o['case']} | " + " | ".join(cells) + f" | {load} |")
    return "\n".join(lines)


if __name__ == "__main__":
    with open(sys.argv[1]) as a, open(sys.argv[2]) as b:
        print(table(json.load(a), json.load(b)))
