"""The compiled function of a numba kernel for given argument types, to call without dispatch.

Calling a ``numba.njit`` function finds the types of its arguments and picks the compiled
version for them at every call: here about 0.05 us an argument, 0.8 us of the servo tick's
14-argument kernel. Where a kernel is called every tick with arguments that keep their types
(the servo loop's own arrays), the loop takes the compiled version once, with
:func:`specialised`, and calls it directly.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numba


def specialised(kernel: Any, *args: Any) -> Callable[..., Any]:
    """``kernel``'s compiled function for the types of ``args`` (loaded or compiled now).

    The function does not check the types of what it is given: call it only with arguments of
    the same types as ``args`` (the same arrays, or arrays of the same dtype, dimensions and
    layout), and take it again when they change.
    """
    compile_for = getattr(kernel, "compile", None)
    if compile_for is None:  # (numba's JIT disabled: the kernel is the Python function)
        return kernel  # type: ignore[no-any-return]
    return compile_for(tuple(numba.typeof(a) for a in args))  # type: ignore[no-any-return]
