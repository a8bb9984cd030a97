"""A run directory: writing its files atomically (``files``), the lock that keeps one writer per
directory (``lock``) and reading a finished run back (``data``).
"""
