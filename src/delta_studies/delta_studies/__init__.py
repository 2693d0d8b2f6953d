"""Many runs: the Dask engine, the experiment matrix and Monte Carlo through the node graph,
the offline studies, the frontier, the delay study and the benchmarks."""
