"""Behaviour layer: the leader's hierarchical action selection and the formation triggers."""
