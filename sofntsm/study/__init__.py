"""Studies at scale: parameter sweeps, Monte Carlo over seeds and distributions, gain grids.

A study file (TOML) names a base scenario, the controllers and the axes (study_file); the axes are
sampled into points (sampling); every point becomes a scenario file of its own that includes the base
and is loaded as any scenario is (points); the runs go to a local process pool, Dask or Ray (engines),
each result kept as it arrives (journal); the table, summary and plots come last (table, summary,
plots). `sofntsm sweep` is cli.register's subcommand."""
