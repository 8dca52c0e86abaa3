"""Grid and exact incremental distance field (signatures; implementation follows)."""
from __future__ import annotations

import math

import numpy as np

from .errors import PlannerError

__all__ = ["Grid", "DistanceField", "FieldStats"]


class Grid:
    """Free mask, heights and extra cost per grid point. Cell (x, y) is ``mask[y, x]``."""

    def __init__(self, width: int, height: int, cell_size: float = 1.0,
                 origin: tuple[float, float] = (0.0, 0.0)):
        raise NotImplementedError


class FieldStats:
    pass


class DistanceField:
    def __init__(self, grid: Grid, goals, diagonal: bool = True, corner_cutting: bool = False,
                 max_step: float | None = None, max_slope: float | None = None):
        raise NotImplementedError
