"""``quavmj bench``: the rows of the speed report (``rows``), the plant's per-step timing
(``plant_timing``), the environments' and video's timing (``env_timing``) and the stand-in controller of
the physics-plus-I/O floor (``hover_floor``).
"""
