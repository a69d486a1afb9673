"""The co-simulation: the master algorithm over FMUs (Gauss-Seidel / Jacobi), the in-process loop of the cores, the SSD-to-components step (the libcosim route is benchmarks/libcosim.py)."""
