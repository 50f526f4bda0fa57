"""Pose solvers: weighted Umeyama/Kabsch, RANSAC, ICP refinement."""
