"""Reports: metrics, figures and summaries read from result objects."""
