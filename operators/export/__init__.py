"""Blender side of export: each character's baked performance to FBX, glTF (.glb) and BVH.

* :mod:`.performance`: :func:`~.performance.export_performance` (the operator, the sidebar's
  *Export* panel and the bake CLI's ``--export`` call it) and ``voiceanim.export_performance``;
* :mod:`.formats`: one writer per format, with its axis, scale and animation conventions;
* :mod:`.scene_copy`: the temporary scene FBX and glTF are written from (root motion on the
  hips or on an added root bone), so the user's scene is never changed.
"""
