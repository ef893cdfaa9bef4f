"""Campaign statistics (confidence intervals, runs needed, bootstrap percentiles),
sensitivity of the verdict and the metrics to the dispersed factors, kept run histories,
and the report fragment of a linear screen."""
