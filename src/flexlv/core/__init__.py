"""Compiled numerical core of flexlv.

Floats and arrays only: no I/O, no plotting, no units library. Every function here is
compiled with numba (``cache=True``) and is a pure function of its arguments.
"""
