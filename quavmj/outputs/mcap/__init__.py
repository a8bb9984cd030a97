"""Runs as MCAP files of ROS 2 messages (CDR), for Foxglove, PlotJuggler and rosbag tools (issue 41).

``schemas`` (the message definitions), ``cdr`` (fixed-layout records, many at once), ``topics``
(profiles, topic names and each message's fields from the log), ``container`` (the MCAP records),
``source`` (reading the log a window at a time), ``writer`` (the loop), ``export`` (run directory
or Result to file), ``cli`` (``quavmj export``).
"""
