"""What a run leaves behind: its directory (``rundir``), the rerun recording (``rerun``), the video
(``video``), the MCAP export (``mcap``), and the units and labels every output shares."""
