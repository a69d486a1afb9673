"""Tools around the models: the FMU builds, check-controller, new-controller, the docs generator, benchmarks."""
