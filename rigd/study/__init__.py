"""Studies: many runs of the daemon's own loop on the virtual clock (a grid of controllers,
gains and config keys times random plants), on local processes or a Dask cluster, reduced to
one table, a report and plots (docs/studies.md); `rigd tune` optimises gains on such a set."""
