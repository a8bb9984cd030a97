"""Scenarios: the dataclasses a TOML file maps onto, and the typed TOML conversion."""
