"""Lets mplib 0.1.1, the motion planner of ManiSkill's scripted solutions, run under NumPy 2.

Why: `mplib.pymp` (mplib 0.1.1, the version mani-skill 3.0.1 pins) was built with a pybind11 that reads
`PyArray_CopyInto` from slot 82 of NumPy's C-API table. Slot 82 was a duplicate of slot 50 (the same
function), and NumPy 2 removed it: the table holds NULL there. pybind11 copies the table once, while
`mplib.pymp` is imported, and its Eigen type caster then calls that NULL pointer whenever a Python value
becomes an Eigen matrix, so
`mplib.Planner(...)` -> `ArticulatedModel(urdf, srdf, gravity, ...)` dies with SIGSEGV (`call *0x20(%rax)`
with rax = pybind11's npy_api table, entry 4 = slot 82 = NULL; see ManiSkill issue #1100; pybind11 >= 2.12
reads slot 50). NumPy < 2 is no way out here: opencv-python-headless and the rest of the environment need
NumPy 2.

The fix: put slot 50's pointer (PyArray_CopyInto) back into the empty slot 82 of this process's NumPy table
before mplib is imported. NumPy 2 itself and every extension built against it never read slot 82.
"""

import ctypes
import sys

COPY_INTO_SLOT, REMOVED_COPY_INTO_SLOT = 50, 82


def _numpy_api_table():
    from numpy._core import _multiarray_umath

    get_pointer = ctypes.pythonapi.PyCapsule_GetPointer
    get_pointer.restype, get_pointer.argtypes = ctypes.c_void_p, [ctypes.py_object, ctypes.c_char_p]
    return ctypes.cast(get_pointer(_multiarray_umath._ARRAY_API, None), ctypes.POINTER(ctypes.c_void_p))


def restore_removed_copy_into_slot() -> bool:
    """Fill NumPy 2's empty C-API slot 82 with PyArray_CopyInto; True if it had to. Call before `import
    mplib`."""
    import numpy as np

    if int(np.__version__.split(".")[0]) < 2:
        return False  # NumPy 1.x still has the slot
    table = _numpy_api_table()
    if table[REMOVED_COPY_INTO_SLOT]:
        return False  # already filled (an earlier call)
    if "mplib.pymp" in sys.modules:
        raise RuntimeError(
            "mplib was imported before restore_removed_copy_into_slot(): it already holds NumPy 2's "
            "empty slot and would segfault building a Planner. Call it before anything imports mplib."
        )
    if not table[COPY_INTO_SLOT]:
        raise RuntimeError(
            "NumPy's C-API table has no PyArray_CopyInto (slot 50); mplib cannot be made to work."
        )
    table[REMOVED_COPY_INTO_SLOT] = table[COPY_INTO_SLOT]
    return True
