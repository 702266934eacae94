"""Simulators of the true robot: one interface, several back ends (ERK4 here; PyBullet later)."""
