"""Runs of the whole robot: the ground-truth cutting run (and the closed-loop pruning episode)."""
