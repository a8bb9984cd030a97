"""Size and time of the MCAP export of a finished run (docs/recordings/mcap.md quotes its output).

    .venv/bin/quavmj run paper --out runs/paper-mcap --force --quiet
    .venv/bin/python experiments/mcap_export_timing.py runs/paper-mcap [--repeat 3]

Prints the run's own stepping wall time (summary.json ``wall_s``, or with ``--rerun`` the best of
fresh runs made between the exports, under the same load), the export's wall time (the best of
``--repeat``; imports excluded: they are paid once per process) and its CPU time, the file's size
and its message count. The target of issue 41: the export takes at most a quarter of the run's wall time.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--profile", action="store_true", help="also print the top functions of one export")
    ap.add_argument("--rerun", action="store_true",
                    help="run the scenario of RUN_DIR again before each export (the same load for both: on a shared "
                         "machine the run's recorded wall time may be from a quieter moment)")
    args = ap.parse_args()
    from quavmj.config.scenario import load_scenario
    from quavmj.outputs.mcap.export import export_run_dir
    from quavmj.simulation.controller_binding import scenario_control_every

    summary = json.loads((args.run_dir / "summary.json").read_text())
    every = scenario_control_every(load_scenario(args.run_dir / "scenario.toml"))
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run.mcap"
        export_run_dir(args.run_dir, out, control_every=every)  # warm: imports, the controller's construction
        times, walls, cpus = [], [], []
        for _ in range(args.repeat):
            if args.rerun:
                import quavmj

                res = quavmj.run(args.run_dir / "scenario.toml")
                walls.append(res.summary["wall_s"])
            t0, c0 = time.perf_counter(), time.process_time()
            counts = export_run_dir(args.run_dir, out, control_every=every)
            times.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        size = out.stat().st_size
        if args.profile:
            prof = cProfile.Profile()
            prof.runcall(export_run_dir, args.run_dir, out, control_every=every)
            pstats.Stats(prof).sort_stats("cumulative").print_stats(18)
    best = min(times)
    wall = min(walls) if walls else summary["wall_s"]
    print(f"run: {summary['scenario']}, {summary['sim_s']:g} s simulated, {summary['n_agents']} agents, "
          f"stepping wall time {wall:.2f} s" + (f" (best of {len(walls)} reruns: "
                                                 f"{', '.join(f'{w:.2f}' for w in walls)})" if walls else ""))
    print(f"export: best {best:.3f} s of {args.repeat} ({', '.join(f'{t:.3f}' for t in times)}), "
          f"{best / wall:.2f} of the run's wall time (target <= 0.25); CPU time {min(cpus):.3f} s (all threads)")
    print(f"file: {size / 1e6:.1f} MB, {sum(counts.values())} messages on {len(counts)} topics, "
          f"{best / sum(counts.values()) * 1e6:.2f} us per message")


if __name__ == "__main__":
    main()
