"""Which realism stages a scenario enables (``Stage.when`` of ``quavmj.simulation.pipeline``).

Kept apart from the stages themselves so that deciding imports none of their kernels: a run
that enables none of them (the paper's) pays nothing for them, not even the import.
"""

from __future__ import annotations

__all__ = ["sensors_on", "neighbours_on", "command_link_on", "ideal_airframe", "lagged_airframe", "rotor_airframe",
           "aerodynamics_on", "collisions_on"]


def sensors_on(sc) -> bool:
    """``[sensors] enabled``: the controller is given measurements (``stages.sensing``)."""
    return bool(sc.sensors.enabled)


def neighbours_on(sc) -> bool:
    """``[network] enabled``: neighbour states over the network (``stages.neighbour``)."""
    return bool(sc.network.enabled)


def command_link_on(sc) -> bool:
    """``network.command_link = "radio"``: commands over a radio link (``stages.command``)."""
    return sc.network.command_link == "radio"


def ideal_airframe(sc) -> bool:
    """``airframe.model = "ideal"``, no command lag: the commands act as they are (``stages.actuation``)."""
    return sc.airframe.model == "ideal" and not sc.airframe.command_lag > 0


def lagged_airframe(sc) -> bool:
    """``airframe.model = "ideal"`` with ``command_lag`` > 0: the commands act through a lag (``stages.lag``)."""
    return sc.airframe.model == "ideal" and sc.airframe.command_lag > 0


def rotor_airframe(sc) -> bool:
    """``airframe.model = "rotors"``: mixer, rotor lag, the rotors' wrench (``stages.rotor``)."""
    return sc.airframe.model == "rotors"


def aerodynamics_on(sc) -> bool:
    """Any of ``[aerodynamics]`` on (rotor airframes only): ``stages.aero``."""
    a = sc.aerodynamics
    return bool(a.rotor_drag or a.ground_effect or a.downwash)


def collisions_on(sc) -> bool:
    """``physics.collisions = "on"``, or ``"auto"`` on a rotor airframe: ``stages.separation``."""
    return sc.physics.collisions == "on" or (sc.physics.collisions == "auto" and sc.airframe.model == "rotors")
