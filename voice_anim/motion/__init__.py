"""Motion: BVH files, the 16-joint rig, joint mapping, retargeting, foot IK and quality metrics.

The data flow is ``bvh.read_bvh`` (file -> :class:`~.clip.Motion` arrays) ->
``mapping.resolve_mapping`` (source joints -> rig joints) -> ``skeleton.source_skeleton`` (the
source reduced to the rig's bones, rest-aligned) -> ``retarget.retarget`` (rotations into each
rig joint's frame and DOF, foot locking with ``ik``) -> ``metrics.evaluate``; ``bvh_writer``
writes the result back as BVH text. ``library`` holds the built-in clips, already on the rig.
"""
