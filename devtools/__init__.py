"""Developer-only helpers shared by the tests and the benchmarks; never shipped in the extension.

* ``paths``: the project root and the shared data folder beside it (``../shared``).
* ``audio``: real test audio (espeak-ng synthesis, noise, the Speech Commands clips).
* ``planner_reference``: exact shortest paths with scipy, the planner's reference.

Importable as ``devtools`` from the project root (``./run`` puts it on ``PYTHONPATH``, and
``tests/conftest.py`` on ``sys.path``). Nothing here imports the tests or the benchmarks.
"""
