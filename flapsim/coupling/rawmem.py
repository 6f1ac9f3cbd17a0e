"""Raw memory from numba: typed pointers from addresses, and arrays over them that hold no reference.

An array that numba slices out of another carries the parent's reference count: making one and dropping it
costs an atomic increment and decrement, which a step that cuts ~50 views out of its state buffer per wing pays
hundreds of times.  An array made by :func:`f64_view` over the buffer's address has no owner to count: the
caller keeps the buffer alive for as long as the view is used (within one kernel call here).

Used by :mod:`flapsim.coupling.fastpath` (views into a session's buffers) and :mod:`flapsim.coupling.native`
(MuJoCo's structs).  Nothing here imports MuJoCo.
"""

from __future__ import annotations

import numba
from numba import types
from numba.extending import intrinsic

__all__ = ["f64p", "i64p", "i32p", "u8p", "load_ptr", "f64_view"]


def _ptr_intrinsic(nbtype):
    @intrinsic
    def ptr(typingctx, addr):
        sig = types.CPointer(nbtype)(types.intp)

        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], context.get_value_type(types.CPointer(nbtype)))

        return sig, codegen

    return ptr


#: Typed pointers from an address (an integer): float64, int64, int32, uint8.
f64p, i64p, i32p = _ptr_intrinsic(types.float64), _ptr_intrinsic(types.int64), _ptr_intrinsic(types.int32)
u8p = _ptr_intrinsic(types.uint8)


@numba.njit(inline="always")
def load_ptr(addr):
    """The pointer (an address) stored at ``addr``."""
    return numba.carray(i64p(addr), 1)[0]


@numba.njit(inline="always")
def f64_view(addr, shape):
    """A float64 C-ordered array of ``shape`` (an int or a tuple) at ``addr``, holding no reference."""
    return numba.carray(f64p(addr), shape)
