"""Blender side of motion: add characters, import and retarget clips, batch export."""
