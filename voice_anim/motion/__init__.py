"""Motion: BVH files, the 16-joint rig, joint mapping, retargeting, foot IK and quality metrics.

The data flow is ``bvh.read_bvh`` (file -> :class:`~.bvh.Motion` arrays) ->
``mapping.resolve_mapping`` (source joints -> rig joints) -> ``retarget.retarget``
(rest alignment, rotations into each rig joint's frame and DOF, foot locking with ``ik``) ->
``metrics.evaluate``; ``bvh_writer`` writes the result back as BVH text. ``library`` holds the
built-in clips, already on the rig.
"""
