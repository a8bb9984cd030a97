"""The paper's experiment set (section 4) and the errata set (controllers/README.md §13), as scenario overrides.

Each experiment is one ``quavmj.run("paper", overrides=...)``. The names are the run
directories under ``DIR/runs/`` and the keys the figures, tables and report look up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from quavmj.physics.disturbances import PAPER_A1, PAPER_W1

__all__ = ["Experiment", "MAIN", "ERRATA", "STEADY_LATERAL", "STEADY_X", "UNDIRECTED_PATH"]


@dataclass(frozen=True)
class Experiment:
    """One run: its directory name, the overrides on the paper scenario, and what it shows."""

    name: str
    overrides: dict[str, Any] = field(default_factory=dict)
    title: str = ""
    #: A literal reading: being rejected before it can run (e.g. an undefined barrier at t = 0) is a result.
    literal: bool = False
    #: Log every k-th step. Keep 1 for anything judged on constraints: a decimated log misses
    #: short crossings (the clamp-at-bound run crosses the tilt bound by 0.9 mrad for a few ms).
    log_every: int = 1


# Strong D2 with the nominal D1 (controllers/README.md §14: "the strong attitude disturbance alone, with nominal D1").
_NOMINAL_D1 = {"kind": "sinusoids", "a1": [list(r) for r in PAPER_A1], "w1": [list(r) for r in PAPER_W1]}

#: A steady 4 m/s² lateral acceleration (correction #16 in controllers/README.md §13): w1 = 0, ph1 = π/2 -> a1 sin(π/2) = a1. Lateral =
#: along the body y axis at ψ_d = 0.5 rad, (−sin ψ_d, cos ψ_d, 0), so rejecting it is a pure 22° roll.
_PSI_D = 0.5
STEADY_LATERAL = {"kind": "sinusoids", "a1": [-4.0 * math.sin(_PSI_D), 4.0 * math.cos(_PSI_D), 0.0],
                  "w1": [0.0, 0.0, 0.0], "ph1": [math.pi / 2] * 3}
#: The same 4 m/s² along world x: mostly pitch, only ≈ 10.6° of roll (below the literal form's ≈ 15° limit).
STEADY_X = {"kind": "sinusoids", "a1": [4.0, 0.0, 0.0], "w1": [0.0, 0.0, 0.0], "ph1": [math.pi / 2] * 3}

#: The undirected path 1 - 2 - 3 - 4 with the leader pinned to QUAV 1 (paper §2.1 read literally, correction #17 in controllers/README.md §13).
UNDIRECTED_PATH = {
    "graph.kind": "custom",
    "graph.adjacency": [[0, 1, 0, 0], [1, 0, 1, 0], [0, 1, 0, 1], [0, 0, 1, 0]],
    "graph.pinning": [1, 0, 0, 0],
    "graph.allow_cycles": True,
}

MAIN: tuple[Experiment, ...] = (
    Experiment("nominal_aetm", {"controller.trigger": "aetm"}, "nominal, AETM (the paper's method)"),
    Experiment("nominal_fixed", {"controller.trigger": "fixed"}, "nominal, fixed threshold 0.03"),
    Experiment("nominal_time", {"controller.trigger": "time"}, "nominal, time-driven"),
    Experiment("tgeso_warm", {"controller.observer": "tgeso", "controller.init": "warm"}, "TGESO, warm start"),
    Experiment("eso_warm", {"controller.observer": "eso", "controller.init": "warm"}, "fixed-gain ESO (ε ≡ 80), warm start"),
    Experiment("tgeso_cold", {"controller.observer": "tgeso", "controller.init": "cold"}, "TGESO, cold start"),
    Experiment("eso_cold", {"controller.observer": "eso", "controller.init": "cold"}, "fixed-gain ESO (ε ≡ 80), cold start"),
    Experiment("strong_d2", {"disturbance": [_NOMINAL_D1, {"kind": "strong", "d1": False, "d2": True}]},
               "strong D2 (amplitude 100) with nominal D1"),
    Experiment("strong_d1d2", {"disturbance": [{"kind": "strong", "d1": True, "d2": True}]},
               "strong D1 and D2 (amplitude 100)"),
)

#: Each literal reading that controllers/README.md §13 corrects, plus the controls needed to read it.
ERRATA: tuple[Experiment, ...] = tuple(Experiment(e.name, e.overrides, e.title, literal=True) for e in (
    Experiment("errata_gamma_p",
               {"controller.observer_p.gamma": [1.0, 1.0, 1.5], "controller.observer_p.allow_non_hurwitz": True},
               "position TGESO gains γ_p = (1, 1, 1.5) as printed (correction #14)"),
    Experiment("errata_eso_gains",
               {"controller.observer": "eso",
                "controller.observer_p.gamma": [1.0, 3.0, 25.0], "controller.observer_p.allow_non_hurwitz": True,
                "controller.observer_att.gamma": [1.0, 10.0, 100.0], "controller.observer_att.allow_non_hurwitz": True},
               "conventional ESO gains (1, 3, 25) / (1, 10, 100), L_j = γ_j ε₀^j (correction #15)"),
    Experiment("errata_eso_linear",
               {"controller.observer": "eso", "controller.init": "cold",
                "controller.observer_p.gamma": [1.0, 3.0, 25.0], "controller.observer_p.gain_form": "linear",
                "controller.observer_att.gamma": [1.0, 10.0, 100.0], "controller.observer_att.gain_form": "linear"},
               "conventional ESO gains read linearly, L_j = γ_j ε₀, cold start (correction #15, second baseline)"),
    Experiment("errata_signs", {"controller.literal_signs": True}, "printed signs of 3μ and β/2·N⁻¹ in (44), (65) (correction #5)"),
    Experiment("errata_undirected", UNDIRECTED_PATH, "undirected path graph of the paper's §2.1 (correction #17)"),
    Experiment("errata_att_literal_nominal", {"controller.observer_att.innovation": "identity"},
               "literal attitude observer (30), M = I, nominal disturbances (correction #16)"),
    Experiment("errata_att_literal_lateral",
               {"controller.observer_att.innovation": "identity", "disturbance": [STEADY_LATERAL]},
               "literal attitude observer (30), M = I, steady 4 m/s² lateral (body y, 22° roll) alone (correction #16)"),
    Experiment("errata_att_literal_x",
               {"controller.observer_att.innovation": "identity", "disturbance": [STEADY_X]},
               "literal attitude observer (30), M = I, steady 4 m/s² along world x (≈ 10.6° roll) (correction #16)"),
    Experiment("errata_att_hinv_lateral", {"disturbance": [STEADY_LATERAL]},
               "corrected attitude observer (M = H⁻¹), steady 4 m/s² lateral alone (control for correction #16)"),
    Experiment("errata_no_tilt_clamp", {"controller.guards.tilt_clamp": False}, "no desired-tilt clamp G1 (controllers/README.md §10): Σ_d(0) may leave the attitude box, so k_a3 = π/6 − φ_d < 0"),
    Experiment("errata_tilt_clamp_at_bound", {"controller.guards.tilt_max": 0.999 * math.pi / 6},
               "desired tilt clamped only at the constraint itself, 0.999·π/6 instead of 0.9·π/6 (G1, controllers/README.md §10)"),
))
