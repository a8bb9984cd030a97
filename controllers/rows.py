"""Named rows of the controller's stacked arrays: the records' gains and the state ``z``.

A record is one array per loop with named rows (``gains[POS.k1, i, c]``) rather than a tuple of
arrays, so that a kernel reads its gains without taking a reference per array (see
``quavmj.controllers.records``). The names are compile-time constants inside the kernels.
"""

from __future__ import annotations

from collections import namedtuple

__all__ = ["OBS", "POS", "ATT", "TRG", "EXT", "Z"]


def _rows(*names: str):
    """Row indices of a stacked record array, by name (compile-time constants in the kernels)."""
    return namedtuple("Rows", names)(*range(len(names)))


#: rows of ``ObserverRecord.schedule`` (each (N,))
OBS = _rows("kappa", "eps0", "ts")
#: rows of ``PositionRecord.gains`` (each (N,3))
POS = _rows("k1", "k2", "beta1", "beta2", "delta_k", "delta_c", "delta_d", "chibar", "rho", "eta")
#: rows of ``AttitudeRecord.gains`` (each (N,3))
ATT = _rows("k3", "k4", "beta3", "beta4", "delta_k", "delta_c", "delta_d", "chibar", "rho", "eta1", "eta2")
#: rows of ``TriggerRecord.params`` (each (N,))
TRG = _rows("chi", "sigma1", "sigma2", "alpha", "threshold")
#: rows of ``ExtractionRecord.params`` (each (N,))
EXT = _rows("mass", "psi_d", "u3_min", "tilt_max")
#: rows of ``FormationState.z`` (each (N,3))
Z = _rows("xp1", "xp2", "xp3", "xa1", "xa2", "xa3", "y_p", "y_a", "b_p", "b_a", "s_p", "s_a1", "s_a2",
          "sd_p", "sd_a1", "sd_a2", "u_p", "u_a", "f_att")
