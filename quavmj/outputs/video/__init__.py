"""A run's video, rendered offscreen from its logged states: ``render`` (frames and the mp4),
``cameras`` (where a free camera looks) and ``overlay`` (the text drawn on a frame).
"""
