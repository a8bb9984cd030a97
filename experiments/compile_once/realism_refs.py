"""Logs of several realism combinations, saved or compared bit for bit (issue 37).

``save DIR``: run every case of :data:`CASES` and write ``DIR/<case>.npz`` (the run's series,
events and scalar summary entries). ``check DIR``: run them again and compare every array bit
for bit (NaNs at the same places) with the saved files; exit 1 naming the first difference.
Why: a change to how the step loop is compiled must not change one bit of any run.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

#: name -> overrides of the paper scenario (2 s, N = 4): each realism stage alone, then mixes.
CASES: dict[str, dict] = {
    "sensors": {"sensors.enabled": True, "sensors.mocap.sigma_pos": 5e-4, "sensors.mocap.latency": 0.002,
                "sensors.imu.noise_density": 1e-4},
    "network": {"network.enabled": True, "network.neighbours.latency": 0.01, "network.neighbours.loss.kind": "bernoulli",
                "network.neighbours.loss.p": 0.05},
    "radio": {"network.command_link": "radio", "network.commands.latency": 0.002,
              "network.commands.loss.kind": "bernoulli", "network.commands.loss.p": 0.05},
    "lag": {"airframe.command_lag": 0.02},
    "rotors_se3": {"controller.kind": "se3", "airframe.model": "rotors"},
    "rotors_aero_se3": {"controller.kind": "se3", "airframe.model": "rotors", "aerodynamics.downwash": True,
                        "aerodynamics.rotor_drag": True, "aerodynamics.ground_effect": True},
    "collisions": {"physics.collisions": "on"},
    "sensors_network_radio": {"sensors.enabled": True, "sensors.mocap.sigma_pos": 5e-4, "network.enabled": True,
                              "network.neighbours.latency": 0.01, "network.command_link": "radio",
                              "network.commands.latency": 0.002},
}
DURATION = 2.0


def run_case(name: str) -> dict[str, np.ndarray]:
    import quavmj

    res = quavmj.run("paper", overrides={"duration": DURATION, **CASES[name]})
    out = {f"series/{k}": np.asarray(v) for k, v in res.series.items()}
    out.update({f"events/{k}": np.asarray(v) for k, v in res.events.items()})
    for k, v in res.summary.items():
        if isinstance(v, (int, float, bool)) and not k.endswith("_s") and k not in ("real_time_factor",):
            out[f"summary/{k}"] = np.asarray(v)
    out["status"] = np.asarray(res.status)
    return out


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a).reshape(-1).view(np.uint8)


def compare(name: str, ref: dict, new: dict) -> str | None:
    if set(ref) != set(new):
        return f"{name}: keys differ: {sorted(set(ref) ^ set(new))}"
    for k in sorted(ref):
        a, b = ref[k], new[k]
        if a.shape != b.shape or a.dtype != b.dtype:
            return f"{name}: {k}: {a.dtype}{a.shape} vs {b.dtype}{b.shape}"
        if a.dtype.kind in "fc":
            if not np.array_equal(_bits(a), _bits(b)):
                return f"{name}: {k}: values differ (max |d| {np.nanmax(np.abs(a - b))})"
        elif not np.array_equal(a, b):
            return f"{name}: {k}: values differ"
    return None


def main(argv: list[str]) -> int:
    mode, folder = argv[0], Path(argv[1])
    names = argv[2:] or list(CASES)
    folder.mkdir(parents=True, exist_ok=True)
    bad = 0
    for name in names:
        new = run_case(name)
        path = folder / f"{name}.npz"
        if mode == "save":
            np.savez(path, **new)
            print(f"saved {path} ({new['status']})", flush=True)
            continue
        with np.load(path) as f:
            ref = {k: f[k] for k in f.files}
        why = compare(name, ref, new)
        print(f"{name}: {'bit for bit' if why is None else why}", flush=True)
        bad += why is not None
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
