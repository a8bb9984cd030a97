"""Monte-Carlo and parameter sweeps: the sweep file's schema (``spec``), its expansion into runs
(``plan``), running them (``runner``), their results and aggregates (``results``, ``metrics``) and the
scaling benchmark (``scaling``). Where the runs execute is :mod:`quavmj.processes`.
"""
