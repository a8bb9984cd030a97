"""Record the reference runs that pin the simulation bit for bit (tests/simulation/test_reference_runs.py).

Run it only on purpose: when a change is *meant* to alter results, after checking the diff.
It writes ``reference_runs.json``: per case, the SHA-256 of every member of the run's series, and
the versions of the numerical stack that give them (a full run whose hashes are all unchanged adds
the installed versions to that list; any change replaces it).

    python tests/data/make_reference.py [--quick]   # --quick: every case except the 40 s run
"""

from __future__ import annotations

import hashlib
import json
import platform
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def array_digest(a: np.ndarray) -> str:
    """SHA-256 of an array's dtype, shape and bytes (C order)."""
    a = np.ascontiguousarray(a)
    h = hashlib.sha256(f"{a.dtype.str}{a.shape}".encode())
    h.update(a.tobytes())
    return h.hexdigest()


def cases() -> dict[str, dict]:
    """name -> keyword arguments of ``quavmj.run`` (plus ``slow``). Every case logs every step
    (``output.log_every = 1``), as when the references were recorded; the shipped scenarios now
    log every 10th (their metrics are taken at every step either way)."""
    from conftest import hover_pd, python_formation, wobble

    every = {"output.log_every": 1}
    return {
        "paper_40s": {"scenario": "paper", "overrides": every, "slow": True},
        "paper_2s": {"scenario": "paper", "overrides": {"duration": 2.0, **every}},
        "paper_fixed_eso_cold_2s": {
            "scenario": "paper",
            "overrides": {"duration": 2.0, "controller.trigger": "fixed", "controller.observer": "eso",
                          "controller.init": "cold", **every},
        },
        "paper_time_2s": {"scenario": "paper", "overrides": {"duration": 2.0, "controller.trigger": "time", **every}},
        "paper_python_loop_1s": {"scenario": "paper", "overrides": {"duration": 1.0, **every},
                                 "controller": python_formation},
        "hover_pd_custom_disturbance_1s": {
            "scenario": "paper", "overrides": {"duration": 1.0, **every}, "controller": hover_pd, "disturbance": wobble,
        },
        "hover_2s": {"scenario": "hover", "overrides": {"duration": 2.0, **every}},
        "swarm64_wrench_2s": {"scenario": str(HERE / "swarm64.toml"), "overrides": every, "slow": True},
    }


def run_case(spec: dict):
    import quavmj
    from quavmj import load_scenario

    sc = load_scenario(spec["scenario"], spec.get("overrides"))
    kwargs = {}
    if "controller" in spec:
        kwargs["controller"] = spec["controller"](sc)
    if "disturbance" in spec:
        kwargs["disturbance"] = spec["disturbance"](sc)
    return quavmj.run(sc, **kwargs)


def main(quick: bool) -> None:
    import mujoco
    import numba

    ref_path = HERE / "reference_runs.json"
    old = json.loads(ref_path.read_text()) if ref_path.exists() else {"cases": {}, "versions": []}
    here = {"mujoco": mujoco.__version__, "numpy": np.__version__, "numba": numba.__version__,
            "python": platform.python_version(), "machine": platform.machine()}
    out = {"versions": [here], "cases": dict(old["cases"])}
    for name, spec in cases().items():
        if quick and spec.get("slow"):
            continue
        res = run_case(spec)
        assert res.status == "ok", (name, res.message)
        out["cases"][name] = {
            "slow": bool(spec.get("slow")),
            "status": res.status,
            "rows": int(res.series["t"].shape[0]),
            "sha256": {k: array_digest(v) for k, v in sorted(res.series.items())},
        }
        print(f"{name}: {len(res.series)} arrays, {res.series['t'].shape[0]} rows")
    if out["cases"] == old["cases"]:  # the same bits: a full run's versions join the verified ones
        out["versions"] = old["versions"] + ([] if quick or here in old["versions"] else [here])
        print(f"every hash unchanged: {len(out['versions'])} verified version sets")
    ref_path.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    sys.path.insert(0, str(HERE.parent))  # tests/: conftest.py holds the test doubles
    main(quick="--quick" in sys.argv)
