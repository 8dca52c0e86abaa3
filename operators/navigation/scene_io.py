"""Gather a Blender scene into the navigation core's inputs, and no more.

* Ground: heights of every grid cell from ray casts straight down onto the ground mesh(es)
  (a ``mathutils.bvhtree.BVHTree`` built from the evaluated world-space triangles). Cells whose
  ray hits nothing have no floor and are blocked.
* Obstacles: every object in the "Voice Anim Obstacles" collection (and its child collections).
  Each becomes an ``ObstacleSpec``: the footprint of its world bounding box (center, size, and
  rotation about Z).
* Targets: empties in the "Voice Anim Targets" collection or flagged ``voice_anim.nav.is_target``;
  named goal points. The first one (by name) is also the default goal "target" unless an object
  is called that.
* Characters: objects flagged ``voice_anim.rig.is_character`` ("Add Voice Anim Character") or
  ``voice_anim.nav.is_character``; numbered 1, 2, ... by name, the order commands use.

Coordinates are Blender ground coordinates (X, Y plane, Z up, metres), which is what the
navigation core works in. A character's forward axis is its local -Y (the rig faces -Y, as in
Blender's front view), so heading h (travel direction (cos h, sin h)) is rotation Z = h + pi/2.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import bpy
import numpy as np
from mathutils import Vector
from mathutils.bvhtree import BVHTree

from .props import OBSTACLES_COLLECTION, TARGETS_COLLECTION

# heading (direction of travel) -> object rotation about Z, for objects whose forward is -Y.
HEADING_TO_ROTATION_Z = math.pi / 2.0


def nav_settings(scene):
    return scene.voice_anim.nav


def _is_character(obj) -> bool:
    settings = getattr(obj, "voice_anim", None)
    if settings is None:
        return False
    rig = getattr(settings, "rig", None)
    if rig is not None and getattr(rig, "is_character", False):
        return True
    return bool(settings.nav.is_character)


def characters(scene) -> list:
    """Objects the simulation drives, in command order (by name)."""
    return sorted((o for o in scene.objects if _is_character(o)), key=lambda o: o.name)


def _collection_objects(coll, scene) -> list:
    if coll is None:
        return []
    in_scene = set(scene.objects)
    return [o for o in coll.all_objects if o in in_scene]


def obstacles_collection(scene, create: bool = False):
    """The scene's obstacles collection (the Scene panel's setting, else the "Voice Anim
    Obstacles" collection), linked to the scene; created when asked."""
    return _chosen_collection(scene, nav_settings(scene).obstacles_collection,
                              OBSTACLES_COLLECTION, create)


def _chosen_collection(scene, chosen, default_name: str, create: bool):
    """``chosen`` (a setting), else the collection named ``default_name``; with ``create``
    made when missing and linked to the scene when it is not in it."""
    coll = chosen or bpy.data.collections.get(default_name)
    if coll is None and create:
        coll = bpy.data.collections.new(default_name)
    if coll is not None and create and coll.name not in scene.collection.children \
            and not any(coll.name in c.children for c in scene.collection.children_recursive):
        scene.collection.children.link(coll)
    return coll


def obstacle_objects(scene) -> list:
    return sorted(_collection_objects(obstacles_collection(scene), scene), key=lambda o: o.name)


def targets_collection(scene, create: bool = False):
    """The scene's targets collection (the Scene panel's setting, else "Voice Anim Targets")."""
    return _chosen_collection(scene, nav_settings(scene).targets_collection, TARGETS_COLLECTION,
                              create)


def target_objects(scene) -> list:
    found = {o.name: o for o in _collection_objects(targets_collection(scene), scene)}
    for obj in scene.objects:
        if obj.voice_anim.nav.is_target:
            found[obj.name] = obj
    return [found[name] for name in sorted(found)]


def _world_bounds(obj) -> np.ndarray:
    """(8, 3) world-space corners of ``obj``'s bounding box."""
    corners = np.array([tuple(c) for c in obj.bound_box], dtype=float)
    mw = np.array(obj.matrix_world, dtype=float)
    return corners @ mw[:3, :3].T + mw[:3, 3]


@dataclass
class ObstacleFootprint:
    """The plain numbers of one obstacle; ``to_spec`` makes the core's ObstacleSpec."""

    name: str
    center: tuple[float, float]
    size: tuple[float, float]
    angle: float
    z_range: tuple[float, float]

    def key(self) -> tuple:
        return (self.name, round(self.center[0], 5), round(self.center[1], 5),
                round(self.size[0], 5), round(self.size[1], 5), round(self.angle, 5))


def obstacle_footprint(obj) -> ObstacleFootprint:
    """Footprint of the world bounding box: the local box, rotated about Z with the object.

    The local box's X and Y edges are scaled by the lengths of the object's world X and Y axes
    projected on the ground, and turned by the heading of its world X axis. A tilted object gets
    the footprint of its upright box (good enough for crates, walls and pillars).
    """
    corners = np.array([tuple(c) for c in obj.bound_box], dtype=float)
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    mw = np.array(obj.matrix_world, dtype=float)
    local_center = np.append((lo + hi) / 2.0, 1.0)
    center = mw @ local_center
    x_axis, y_axis = mw[:3, 0], mw[:3, 1]
    angle = math.atan2(x_axis[1], x_axis[0])
    size = ((hi[0] - lo[0]) * float(np.hypot(*x_axis[:2])),
            (hi[1] - lo[1]) * float(np.hypot(*y_axis[:2])))
    world = _world_bounds(obj)
    return ObstacleFootprint(obj.name, (float(center[0]), float(center[1])),
                             (max(size[0], 1e-6), max(size[1], 1e-6)), angle,
                             (float(world[:, 2].min()), float(world[:, 2].max())))


def gather_obstacles(scene) -> list[ObstacleFootprint]:
    return [obstacle_footprint(o) for o in obstacle_objects(scene)]


def gather_targets(scene) -> dict[str, tuple[float, float]]:
    targets = {}
    for obj in target_objects(scene):
        loc = obj.matrix_world.translation
        targets[obj.name] = (float(loc.x), float(loc.y))
    if targets and "target" not in targets:
        # "go to the target": the empty called Target (any case, "Target.001" too), else the
        # first target by name
        named = sorted(n for n in targets if n.lower().split(".")[0] == "target")
        targets["target"] = targets[named[0] if named else sorted(targets)[0]]
    return targets


# ---------------------------------------------------------------------------------------------
# Ground


def ground_objects(scene, context=None) -> list:
    """The ground mesh(es): the scene setting, else every visible mesh that is not an obstacle,
    a target or a character (or a child of one)."""
    settings = nav_settings(scene)
    if settings.ground_object is not None:
        return [settings.ground_object]
    excluded = set(obstacle_objects(scene)) | set(target_objects(scene))
    chars = set(characters(scene))
    found = []
    for obj in scene.objects:
        if obj.type != 'MESH' or obj in excluded:
            continue
        parent, under_character = obj, False
        while parent is not None:
            if parent in chars:
                under_character = True
                break
            parent = parent.parent
        if under_character:
            continue
        if context is not None and not obj.visible_get(view_layer=context.view_layer):
            continue
        found.append(obj)
    return found


def _world_triangles(obj, depsgraph) -> tuple[np.ndarray, np.ndarray]:
    """World-space vertices (N, 3) and triangles (T, 3) of the evaluated mesh, read in bulk."""
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        mesh.calc_loop_triangles()
        verts = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
        mesh.vertices.foreach_get("co", verts)
        tris = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int32)
        mesh.loop_triangles.foreach_get("vertices", tris)
    finally:
        evaluated.to_mesh_clear()
    verts = verts.reshape(-1, 3).astype(float)
    mw = np.array(obj.matrix_world, dtype=float)
    return verts @ mw[:3, :3].T + mw[:3, 3], tris.reshape(-1, 3)


def ground_geometry(scene, depsgraph, context=None):
    """All ground triangles merged: (vertices (N, 3), triangles (T, 3)), or None when no ground."""
    verts, tris, offset = [], [], 0
    for obj in ground_objects(scene, context):
        v, t = _world_triangles(obj, depsgraph)
        if len(t):
            verts.append(v)
            tris.append(t + offset)
            offset += len(v)
    if not verts:
        return None
    return np.concatenate(verts), np.concatenate(tris)


def fit_extent(geometry, cell_size: float, margin_cells: int = 0):
    """Grid origin and (columns, rows) covering the ground's X, Y bounding box."""
    verts = geometry[0]
    lo, hi = verts[:, :2].min(axis=0), verts[:, :2].max(axis=0)
    width = max(2, int(math.ceil((hi[0] - lo[0]) / cell_size)) + 2 * margin_cells)
    height = max(2, int(math.ceil((hi[1] - lo[1]) / cell_size)) + 2 * margin_cells)
    origin = (float(lo[0]) - margin_cells * cell_size, float(lo[1]) - margin_cells * cell_size)
    return origin, width, height


def cell_centers(origin, width: int, height: int, cell_size: float) -> tuple[np.ndarray, np.ndarray]:
    """World X (W,) and Y (H,) of the grid points: cell (x, y) sits at origin + (x, y) * size.

    The core's Grid uses the same convention (``Grid.cell_to_world``); ``gather_heights`` uses
    the grid's own helper when it has one.
    """
    xs = origin[0] + np.arange(width) * cell_size
    ys = origin[1] + np.arange(height) * cell_size
    return xs, ys


def ray_cast_heights(geometry, xs: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ground height under every grid point: ((H, W) heights, (H, W) hit mask).

    One ray per grid point, cast straight down from above the highest ground vertex, against a
    BVH tree of the ground triangles. Points with no hit get height 0 and hit False.
    """
    height, width = len(ys), len(xs)
    heights = np.zeros((height, width))
    hit = np.zeros((height, width), dtype=bool)
    if geometry is None:
        return heights, hit
    verts, tris = geometry
    tree = BVHTree.FromPolygons(verts.tolist(), tris.tolist(), all_triangles=True)
    top = float(verts[:, 2].max()) + 1.0
    reach = top - float(verts[:, 2].min()) + 2.0
    down = Vector((0.0, 0.0, -1.0))
    ray_cast = tree.ray_cast
    for row, y in enumerate(ys.tolist()):
        for col, x in enumerate(xs.tolist()):
            location = ray_cast(Vector((x, y, top)), down, reach)[0]
            if location is not None:
                heights[row, col] = location.z
                hit[row, col] = True
    return heights, hit


def gather_heights(scene, depsgraph, xs, ys, context=None):
    """Heights and floor mask for the grid points; with no ground mesh: flat floor at z = 0."""
    geometry = ground_geometry(scene, depsgraph, context)
    if geometry is None:
        return np.zeros((len(ys), len(xs))), np.ones((len(ys), len(xs)), dtype=bool)
    return ray_cast_heights(geometry, xs, ys)


def ground_height_at(geometry, x: float, y: float, default: float = 0.0) -> float:
    """Ground height under one world point (used to drop spawned obstacles on the floor)."""
    heights, hit = ray_cast_heights(geometry, np.array([x]), np.array([y]))
    return float(heights[0, 0]) if hit[0, 0] else default


def character_pose(obj) -> tuple[tuple[float, float, float], float]:
    """World position and heading (direction of travel, radians) of a character object."""
    loc = obj.matrix_world.translation
    forward = obj.matrix_world.to_3x3() @ __import__("mathutils").Vector((0.0, -1.0, 0.0))
    if math.hypot(forward.x, forward.y) < 1e-9:
        heading = 0.0
    else:
        heading = math.atan2(forward.y, forward.x)
    return (float(loc.x), float(loc.y), float(loc.z)), heading


def sim_config_kwargs(settings) -> dict:
    """Scene settings -> keyword arguments of the core's ``SimConfig`` (filtered by the caller
    against the fields SimConfig really has)."""
    return {
        "radius": settings.radius,
        "walk_speed": settings.walk_speed,
        "run_speed": settings.run_speed,
        "turn_rate": settings.turn_rate,
        "heading_mode": settings.heading_mode.lower(),
        "max_step": settings.max_step,
        "max_slope": math.tan(settings.max_slope),  # the core wants rise/run
        "clearance": settings.clearance,
        "obstacle_size": (settings.obstacle_size, settings.obstacle_size),
    }
