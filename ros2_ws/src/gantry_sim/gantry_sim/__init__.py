"""Flexure-joint dual-drive H-gantry simulator: plant model, reference and node."""
