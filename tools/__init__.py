"""lipcal's development tools (benchmarks, generators, doc tools; see tools/README.md).

Each is a script (``python tools/NAME.py``); the package lets the tests import them
(``import tools.make_docs``) instead of loading files by path.
"""
