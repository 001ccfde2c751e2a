"""Sensing layer: the world's obstacles, the simulated LIDAR and the perception of obstacles."""
