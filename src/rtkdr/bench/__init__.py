"""Benchmarks as a library: the accuracy suite against the simulator's truth."""
