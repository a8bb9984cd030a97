"""Where runs execute and how their processes end: the local pool and Ray backends (``backends``),
workers that die with their parent (``lifetime``), the reaper of a local Ray (``ray_reaper``) and the
signals that stop a run the way Ctrl-C does (``stop_signals``).
"""
