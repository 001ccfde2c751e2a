"""Results layer: the run log and what is read from it (metrics, files, summary)."""
