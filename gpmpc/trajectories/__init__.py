"""Reference trajectories in task space and their joint-space images."""
