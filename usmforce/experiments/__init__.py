"""One run: scenario files, running a scenario, its metrics, provenance and the paper's numbers."""
