"""What the rig measures: the fault catalog, the timing points and cyclictest, the soak,
sweeps, the paper's experiments, the error budget, bus load, benchmarks and the demo."""
