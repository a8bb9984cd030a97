"""Runs as MCAP files of ROS 2 messages (CDR), for Foxglove, PlotJuggler and rosbag tools (issue 41).

``schemas`` (the message definitions), ``cdr`` (fixed-layout records, many at once), ``topics``
(profiles, topic names and each message's fields from the log), ``container`` (the MCAP records),
``source`` (reading the log a window at a time), ``writer`` (the loop), ``export`` (run directory
or Result to file), ``cli`` (``quavmj export``).
"""

from __future__ import annotations

__all__ = ["check_available"]


def check_available() -> None:
    """Refuse ``output.mcap`` / ``quavmj export`` up front when the ``mcap`` extra is not installed
    (before a run, not after it)."""
    try:
        import mcap.records  # noqa: F401
        import zstandard  # noqa: F401
    except ImportError as err:
        from quavmj.config.schema import ConfigError

        raise ConfigError("output.mcap", f"needs the mcap extra ({err.name} is missing): "
                                         "pip install 'quavmj[mcap]'") from None
