"""Baseline formation controllers (protocol v2 of ``quavmj.controllers.interface``), one package each: ``pid``
(cascaded PID) and ``se3`` (geometric SE(3) tracking), each a ``controller`` (the protocol object), its
``kernel`` (the compiled law) and its ``params``; ``lifecycle`` and ``triggers`` are what both share, and
``formation_input`` the consensus input both laws track."""
