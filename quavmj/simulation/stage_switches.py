"""Which realism stages a scenario enables (``Stage.when`` of ``quavmj.simulation.pipeline``).

Kept apart from the stages themselves so that deciding imports none of their kernels: a run
that enables none of them (the paper's) pays nothing for them, not even the import.
"""

from __future__ import annotations

__all__ = ["sensors_on", "neighbours_on", "command_link_on"]


def sensors_on(sc) -> bool:
    """``[sensors] enabled``: the controller is given measurements (``sensing_stage``)."""
    return bool(sc.sensors.enabled)


def neighbours_on(sc) -> bool:
    """``[network] enabled``: neighbour states over the network (``neighbour_stage``)."""
    return bool(sc.network.enabled)


def command_link_on(sc) -> bool:
    """``network.command_link = "radio"``: commands over a radio link (``command_stage``)."""
    return sc.network.command_link == "radio"
