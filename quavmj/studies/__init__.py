"""Many runs: the paper's reproduction (``paper``), sweeps (``sweep``) and the robustness atlas
(``robustness``)."""
