"""Helpers shared by the tests (never tests themselves): import them as ``tests.support.<name>``.

* ``ui_check``: a checking stand-in for ``UILayout``, to run panels' ``draw()``.
* ``scene``: builders of Blender scenes (characters, targets, obstacle boxes).
* ``model_server``: a speech-model zip and an HTTP server on 127.0.0.1 that serves it.

Helpers the benchmarks use too (test audio, the planner reference, the paths) are in the
top-level ``devtools`` package, so that no benchmark imports the tests.
"""

#: The module name of the extension once installed from its zip into the test profile.
ADDON_MODULE = "bl_ext.user_default.voice_anim"
