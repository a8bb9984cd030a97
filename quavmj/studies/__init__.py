"""Many runs: the paper's reproduction and its claims, sweeps and their backends, benchmarks."""
