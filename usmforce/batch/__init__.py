"""Many runs: sweep files, the bundle shipped to workers, local and dask executors, result tables."""
