"""The video's cameras: where a free MuJoCo camera looks, frame by frame, from the agents' positions.

``"formation"`` (default) frames every agent, its reference and the leader as the formation moves
(from the side, 30° down); ``"top"`` looks straight down on the same; ``"agent:<i>"`` follows agent i
from 3 m. The framing distance of a whole run is fixed from the run's largest extent (no zoom
pumping); a live environment frames what it sees now.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["CameraSpec", "parse_camera", "CAMERAS"]

#: The camera names ``--camera`` takes (``agent:<i>`` with an agent's index).
CAMERAS = ("formation", "top", "agent:<i>")


@dataclass(frozen=True)
class CameraSpec:
    """A camera: ``kind`` ``"formation"``, ``"top"`` or ``"agent"`` (with ``agent``)."""

    kind: str
    agent: int = -1
    azimuth: float = 120.0  # deg
    elevation: float = -30.0  # deg
    fovy: float = 45.0  # deg, MuJoCo's free-camera default

    def distance(self, extent: float) -> float:
        """How far to stand to fit a sphere of radius ``extent`` [m] in the view (and 0.5 m around it)."""
        if self.kind == "agent":
            return 3.0
        return (extent + 0.5) / math.tan(math.radians(self.fovy) / 2)

    def place(self, cam, points: np.ndarray, extent: float | None = None) -> None:
        """Point ``cam`` (a ``mujoco.MjvCamera``) at ``points (M, 3)`` (agents, references, leader)."""
        import mujoco

        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        if self.kind == "agent":
            centre = points[self.agent]
            ext = 0.0
        else:
            lo, hi = points.min(axis=0), points.max(axis=0)
            centre = 0.5 * (lo + hi)
            ext = float(np.linalg.norm(hi - lo)) / 2 if extent is None else extent
        cam.lookat[:] = centre
        cam.distance = self.distance(ext)
        cam.azimuth = self.azimuth if self.kind != "top" else 90.0
        cam.elevation = -89.9 if self.kind == "top" else self.elevation


def parse_camera(name: str, n: int) -> CameraSpec:
    """``"formation"``, ``"top"`` or ``"agent:<i>"`` (0 ≤ i < n); ValueError naming the camera otherwise."""
    if name in ("formation", "top"):
        return CameraSpec(name)
    kind, sep, index = name.partition(":")
    if kind == "agent" and sep:
        try:
            i = int(index)
        except ValueError:
            i = -1
        if 0 <= i < n:
            return CameraSpec("agent", agent=i)
        raise ValueError(f"camera {name!r}: agent must be an index 0 … {n - 1}")
    raise ValueError(f"camera {name!r}: unknown (cameras: {', '.join(CAMERAS)})")
