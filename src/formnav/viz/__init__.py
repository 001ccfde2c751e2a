"""Plots of a run log (the only place matplotlib is imported)."""
