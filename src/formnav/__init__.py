"""formnav: reactive leader-follower formation control of car-like vehicles."""

__version__ = "0.1.0"
