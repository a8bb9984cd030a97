"""Who may import whom: quavmj's layers, lowest first, declared once (``tests/package/test_layering.py`` checks every
import of the package against this table, function-level and type-checking imports included).

A module may import its own package and any package of a lower layer, never one of its own layer or above.
The root ``quavmj`` (its lazy public names and ``__version__``) may be imported by any module.
"""

from __future__ import annotations

__all__ = ["LAYERS", "layer_of"]

#: Lowest first. Each entry: the packages (or single modules) of one layer.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("quavmj.errors", "quavmj.outputs", "quavmj.studies"),  # the exception base; two docstring-only roots
    ("quavmj.controllers",),  # pure control code: numpy and numba only, no MuJoCo, no testbed module
    ("quavmj.config.schema",),  # the schema toolkit: typed keys, their errors
    ("quavmj.numba_opt", "quavmj.cache"),  # where kernels compile and are cached
    ("quavmj.physics",),  # MuJoCo scene, airframes, disturbances, sensors: pure dynamics kernels
    ("quavmj.config",),  # the typed scenario (builds the controllers' parameter types, the physics presets)
    ("quavmj.network",),  # links, loss and connectivity between agents
    ("quavmj.outputs.units", "quavmj.outputs.labels", "quavmj.outputs.rundir"),  # a run directory's files
    ("quavmj.outputs.rerun",),  # the recording the runner feeds while it steps
    ("quavmj.outputs.mcap",),  # ROS 2 messages from a run's arrays
    ("quavmj.simulation",),  # one run: the declared pipeline, its stages, the runner
    ("quavmj.outputs.video",),  # a finished run rendered offscreen
    ("quavmj.processes",),  # where runs execute (pools, Ray) and how their processes end
    ("quavmj.studies.sweep",),  # many runs: sweeps
    ("quavmj.studies.robustness", "quavmj.studies.paper"),  # the atlas; the paper's reproduction
    ("quavmj.envs",),  # gymnasium / PettingZoo environments over the pipeline
    ("quavmj.bench",),  # speed rows over everything below
    ("quavmj.cli",),  # the command, one module per subcommand
    ("quavmj.experiments",),  # scripts shipped with the package
)


def layer_of(module: str) -> tuple[int, str] | None:
    """``(layer index, unit)`` of a dotted module name (the longest unit that is a prefix), or None for the
    root ``quavmj``, ``quavmj.layers`` and modules outside the table."""
    best: tuple[int, str] | None = None
    for i, units in enumerate(LAYERS):
        for u in units:
            if (module == u or module.startswith(u + ".")) and (best is None or len(u) > len(best[1])):
                best = (i, u)
    return best
