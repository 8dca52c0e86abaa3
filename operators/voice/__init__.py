"""Blender side of voice: listening, typed commands and the speech-model download."""
