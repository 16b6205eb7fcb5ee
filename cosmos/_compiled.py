"""numba for the kernels, loaded without scipy; a kernel's compiled function, to call directly.

Every module that holds kernels takes ``numba`` from here. Loading the first kernel (compiled
or from numba's cache) loads numba's implementations of numpy, among them
``numba.np.arraymath``, which at its import checks that scipy's BLAS can be imported: that
imports ``scipy.linalg``, 0.3-0.7 s of a short ``cosmos run`` here. No kernel of COSMOS calls
BLAS or LAPACK (``np.dot``, ``@``, ``np.linalg``: the small linear algebra of a tick is written
out in :mod:`cosmos.control._linalg`), so that module is imported here with scipy's BLAS hidden
from it. The check's only use is inside numba (``np.correlate`` and ``np.convolve`` then take
their plain loop, not BLAS); ``np.dot`` and ``np.linalg`` in a kernel compiled later still
find scipy, which numba imports when it types them.

Calling a ``numba.njit`` function finds the types of its arguments and picks the compiled
version for them at every call: here about 0.05 us an argument, 0.8 us of the servo tick's
14-argument kernel. Where a kernel is called every tick with arguments that keep their types
(the servo loop's own arrays), the loop takes the compiled version once, with
:func:`specialised`, and calls it directly.

The first run after an install (or after a change to a kernel's module) compiles the kernels
it uses, up to a minute of silence; :func:`announce_compiling` says so on a terminal, so that
it is not taken for a hang.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any, TextIO

import numba

_BLAS = "scipy.linalg.cython_blas"


def _load_array_maths() -> None:
    """Import ``numba.np.arraymath`` with scipy's BLAS hidden (an import of it fails)."""
    if "numba.np.arraymath" in sys.modules or _BLAS in sys.modules:
        return  # (loaded already, or scipy's BLAS is: nothing left to save)
    sys.modules[_BLAS] = None  # type: ignore[assignment]  # (import raises ImportError)
    try:
        import numba.np.arraymath  # noqa: F401
    except ImportError:  # (another numba: it loads its own way, with the check)
        pass
    finally:
        if sys.modules.get(_BLAS, False) is None:
            del sys.modules[_BLAS]


_load_array_maths()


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


#: What a terminal is told when numba starts compiling (:func:`announce_compiling`).
COMPILING = ("cosmos: compiling the servo's kernels for this machine (numba; the first run "
             "after an install takes up to a minute, later runs load them from its cache)")


class _Announcer(numba.core.event.Listener):  # type: ignore[misc]
    """Writes :data:`COMPILING` on its stream at the first compilation it hears of."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.said = False

    def on_start(self, event: Any) -> None:
        if not self.said:
            self.said = True
            self.stream.write(f"\r\x1b[K{COMPILING}\n")  # (a progress line's place cleared)
            self.stream.flush()

    def on_end(self, event: Any) -> None:
        pass


def announce_compiling(stream: TextIO) -> Callable[[], None]:
    """Say on ``stream``, if it is a terminal, once, when numba starts compiling a kernel.

    A kernel loaded from numba's cache is not compiled, and says nothing. Returns the function
    that stops listening (call it when the command ends).
    """
    if not getattr(stream, "isatty", lambda: False)():
        return lambda: None
    from numba.core import event

    listener = _Announcer(stream)
    event.register("numba:compile", listener)
    return lambda: event.unregister("numba:compile", listener)
