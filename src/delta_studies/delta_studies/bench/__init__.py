"""Benchmarks: the node graph, the plant model, the recorder (run through scripts/bench_*)."""
