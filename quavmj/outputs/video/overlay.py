"""The text a video frame carries: time, the worst tracking error, and the run's events once reached.

Drawn with Pillow (a dependency of imageio, so of the ``video`` extra) as white text outlined in
black, readable on the sky and on the floor alike, in the frame's top-left corner.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

__all__ = ["Event", "run_events", "overlay_lines", "draw_overlay"]

_WHITE = (255, 255, 255)
_RED = (255, 96, 96)

#: (time [s], text): shown on every frame from that time on.
Event = tuple[float, str]


def run_events(summary: dict) -> list[Event]:
    """A finished run's events for the overlay: the first constraint violation and how the run ended."""
    events: list[Event] = []
    first = [(t, group, a["agent"]) for a in summary.get("agents", [])
             for group, t in (a.get("first_violation_s") or {}).items() if t is not None]
    if first:
        t, group, agent = min(first)
        events.append((float(t), f"{group} bound broken at {t:.2f} s (agent {agent})"))
    if summary.get("status") not in (None, "ok"):
        message = (summary.get("message") or "").splitlines()
        text = f"{summary['status']}: {message[0]}" if message else str(summary["status"])
        events.append((float(summary.get("sim_s", 0.0)), text[:90]))
    return events


def overlay_lines(name: str, t: float, pos: np.ndarray, refs: np.ndarray, speed: float = 1.0,
                  events: list[Event] = ()) -> list[tuple[str, tuple[int, int, int]]]:
    """The overlay of a frame at time ``t`` [s] of agents at ``pos (N, 3)`` with references ``refs (N, 3)``."""
    err = np.linalg.norm(np.asarray(pos, float) - np.asarray(refs, float), axis=1)
    head = f"{name}   t = {t:6.2f} s" + (f"   x{speed:g}" if speed != 1.0 else "")
    lines = [(head, _WHITE)]
    if err.size and np.isfinite(err).any():
        i = int(np.nanargmax(err))
        lines.append((f"tracking error max {1e3 * err[i]:.1f} mm (agent {i})", _WHITE))
    lines += [(text, _RED) for at, text in events if t >= at - 1e-9]
    return lines


@lru_cache(maxsize=8)
def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)  # Pillow's scalable default (needs FreeType)
    except (TypeError, OSError, AttributeError):
        return ImageFont.load_default()


def draw_overlay(frame: np.ndarray, lines: list[tuple[str, tuple[int, int, int]]]) -> np.ndarray:
    """``frame (H, W, 3) uint8`` with ``lines`` written in its top-left corner (a new array)."""
    from PIL import Image, ImageDraw

    h = frame.shape[0]
    size = max(10, h // 32)
    img = Image.fromarray(frame)
    draw = ImageDraw.Draw(img)
    font = _font(size)
    y = size // 2
    for text, colour in lines:
        draw.text((size // 2, y), text, fill=colour, font=font, stroke_width=max(1, size // 8), stroke_fill=(0, 0, 0))
        y += int(1.35 * size)
    return np.asarray(img)
