"""How many step loops the quick robustness study compiles, per-combination against shared.

``python study_loops.py``: every grid cell of the quick study (the bisection rounds only revisit
these combinations) -> its controller's kernel, the stages its scenario enables and what the
controller commands; counts the distinct generated loops before issue 37 (one per combination of
stages) and after (the lean loop for the paper's stages, one shared realism loop otherwise). No
run is flown, nothing compiles.
"""

from __future__ import annotations

from quavmj.simulation import controller_binding as binding
from quavmj.simulation import pipeline
from quavmj.simulation.compose import build_controller
from quavmj.studies.robustness.atlas import grid_cells
from quavmj.studies.robustness.cells import cell_scenario
from quavmj.studies.robustness.spec import load_study


def main() -> int:
    spec = load_study("experiments/robustness.toml").quick()
    paper = pipeline.select(None)
    before, after, kernels = set(), set(), {}
    cells = grid_cells(spec)
    for cell in cells:
        sc = cell_scenario(spec, cell)
        ctrl = build_controller(sc)
        kernel = binding.kernel_of(ctrl)
        key = (getattr(kernel, "py_func", kernel).__qualname__ if kernel is not None else None,
               len(getattr(ctrl, "kernel_args", ())), binding.commands(ctrl, sc))
        kernels[key] = cell.controller
        chosen = pipeline.select(sc)
        before.add((key, tuple(s.kernel for s in chosen)))
        after.add((key, "lean" if chosen == paper else "shared"))
    print(f"{len(cells)} grid cells, {len(kernels)} controller kernels: {sorted(set(kernels.values()))}")
    print(f"distinct step loops: {len(before)} per combination of stages (before), {len(after)} lean/shared (after)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
