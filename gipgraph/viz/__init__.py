"""Pictures of results: `plot.plot_result` (the figure of `gipgraph plot`)."""
