"""Navigation: the ground grid, the incremental distance field, and the crowd simulation.

``grid.Grid`` holds free cells, heights and extra costs; ``distance_field.DistanceField`` keeps
exact distances to a set of goal cells and updates them incrementally when the grid changes;
``simulation.Simulation`` steps every character each frame: ``goals`` aims the goal seekers
down shared fields, ``steering`` keeps characters apart and on the grid, ``command_table``
handles the commands, ``locomotion`` picks their clips. ``model`` holds the data types
(``NavState`` is what a character is doing, as a code) and ``report`` summarises a run.
"""
from .distance_field import DistanceField, FieldStats
from .grid import Grid
from .model import NavState
from .simulation import Simulation

__all__ = ["DistanceField", "FieldStats", "Grid", "NavState", "Simulation"]
