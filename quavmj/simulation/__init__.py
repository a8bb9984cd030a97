"""One run: the declared step pipeline, its compiled and Python loops, the log buffers, and the
runner that composes physics, controller and outputs (the only layer that imports both)."""
