"""Benchmarks of quavmj's own costs beyond the step loop's speed (``quavmj bench --cold``)."""
