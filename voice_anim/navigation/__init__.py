"""Navigation: the ground grid, the incremental distance field, and the crowd simulation.

``grid.Grid`` holds free cells, heights and extra costs; ``distance_field.DistanceField`` keeps
exact distances to a set of goal cells and updates them incrementally when the grid changes;
``simulation.Simulation`` steps every character each frame (``steering`` keeps them apart,
``locomotion`` picks their clips) and ``report`` summarises a run.
"""
from .distance_field import DistanceField, FieldStats
from .grid import Grid
from .simulation import Simulation

__all__ = ["DistanceField", "FieldStats", "Grid", "Simulation"]
