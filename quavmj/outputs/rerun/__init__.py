"""The rerun recording of a run: the writer's protocol (``recorder``), its background writer
(``writer_thread``), what it logs per view (``world``, ``plots``, ``network``, ``rows``, ``batch``), the
layout (``layout``, ``blueprint``), the airframe drawn (``geometry``) and opening it (``viewer``).
"""
