"""Blender side of voice: listening, typed commands, the speech-model download and its paths."""
