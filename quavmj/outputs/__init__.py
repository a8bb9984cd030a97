"""What a run leaves behind: the run directory's files, the rerun recording, the figures."""
