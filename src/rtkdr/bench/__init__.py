"""Benchmarks as a library: the accuracy suite and the robustness matrix against the simulator's truth, the long run."""
