"""Many logs at once: ``tiltcan process LOG [LOG ...]`` in parallel processes or on Dask,
and ``tiltcan evaluate`` over many output logs (per-log tables plus a fleet summary)."""
