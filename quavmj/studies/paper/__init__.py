"""The paper's reproduction: its experiment set (``experiments``), the claims computed from run data
(``claims``), figures 3-19 (``figures``), the report (``reproduce``) and the baselines beside it
(``compare``).
"""
