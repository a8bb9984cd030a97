"""How the step loops are compiled: the shared realism loop's null states."""
