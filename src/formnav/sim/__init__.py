"""Simulation layer: state, set-up, step records, the one ``step()``, the time loops."""
