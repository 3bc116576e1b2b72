"""Studies: many points of the existing computations, on a Dask cluster."""
