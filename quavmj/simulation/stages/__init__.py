"""The stages of one step, one module per stage family.

``core`` holds the stages every run has (state read-out, transmissions, disturbances, actuation, the log);
the others are the optional stages a scenario switches on (``switches`` says which key selects which):
``measure`` (constraint margins), ``sensing``, ``neighbour``, ``command`` (the command link), ``lag``,
``rotor``, ``aero`` and ``separation``. Their order is declared once, in
:mod:`quavmj.simulation.pipeline`; no stage calls another.
"""
