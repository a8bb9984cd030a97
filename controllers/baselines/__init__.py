"""Baseline formation controllers (protocol v2 of ``quavmj.controllers.interface``): one module each."""
