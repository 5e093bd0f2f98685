"""The closed-loop simulator: runs, worlds, renders and the benchmark over random worlds."""
