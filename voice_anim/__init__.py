"""voice_anim core: everything that does not need Blender.

BVH reading and writing, the target rig, joint mapping, retarget math, IK, quality metrics,
the navigation grid and planner, the command model and speech recognition. This package never
imports ``bpy``: data crosses into Blender as dataclasses and numpy arrays, and the Blender
side lives in the sibling ``operators`` and ``panels`` packages. A test imports it with
``sys.modules['bpy'] = None`` to keep it that way.
"""
__version__ = "0.1.0"
