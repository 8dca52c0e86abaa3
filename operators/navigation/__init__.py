"""Blender side of navigation: the scene setup, the live and baked simulation, the overlay."""
