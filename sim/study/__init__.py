"""The paper's simulation study: sweep, success metric, Dask runner, report, trade-off bench."""
