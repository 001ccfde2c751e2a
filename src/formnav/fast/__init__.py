"""The compiled engine: the per-step pipeline and its time loop in machine code (numba).

Nothing here compiles at import; every kernel compiles on its first call and is
cached on disk.  :mod:`formnav.step` stays the readable reference engine.
"""
