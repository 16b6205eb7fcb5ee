"""Validation at the edge of the public API: shapes, finiteness, ranges.

The servo loop trusts its inputs; these helpers are what makes that safe. Each raises
:class:`cosmos.errors.ArgumentError` naming the argument and what was expected.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np
import numpy.typing as npt

from cosmos.errors import ArgumentError, CosmosError


def _describe(value: object) -> str:
    if isinstance(value, np.ndarray):
        return f"an array of shape {value.shape}"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def vector(name: str, value: npt.ArrayLike, size: int) -> np.ndarray:
    """Return ``value`` as a new finite float vector of ``size`` components.

    Raises:
        ArgumentError: if it is not numeric, not of that size, or holds NaN or infinity.
    """
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ArgumentError(name, f"a vector of {size} numbers", _describe(value)) from None
    if array.shape != (size,):
        raise ArgumentError(name, f"a vector of {size} numbers", f"shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ArgumentError(name, "finite numbers", f"{array.tolist()}")
    return array


def matrix(name: str, value: npt.ArrayLike, shape: tuple[int, int]) -> np.ndarray:
    """Return ``value`` as a new finite float matrix of ``shape``."""
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ArgumentError(name, f"a {shape[0]}x{shape[1]} matrix", _describe(value)) from None
    if array.shape != shape:
        raise ArgumentError(name, f"a {shape[0]}x{shape[1]} matrix", f"shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ArgumentError(name, "finite numbers", "NaN or infinity")
    return array


def direction(name: str, value: npt.ArrayLike, size: int = 3) -> np.ndarray:
    """Return ``value`` normalised to unit length.

    Raises:
        ArgumentError: if it is not a finite vector of ``size`` or its length is (near) zero.
    """
    array = vector(name, value, size)
    norm = float(np.linalg.norm(array))
    if norm < 1e-12:
        raise ArgumentError(name, "a direction of non-zero length", f"{array.tolist()}")
    return array / norm


def positive(name: str, value: float, *, allow_zero: bool = False) -> float:
    """Return ``value`` as a finite float that is > 0 (or >= 0 with ``allow_zero``)."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ArgumentError(name, "a number", _describe(value)) from None
    ok = number >= 0.0 if allow_zero else number > 0.0
    if not np.isfinite(number) or not ok:
        expected = "a finite number >= 0" if allow_zero else "a finite number > 0"
        raise ArgumentError(name, expected, repr(value))
    return number


def within(name: str, value: np.ndarray, lower: np.ndarray, upper: np.ndarray,
           labels: str = "joint") -> np.ndarray:
    """Check that ``lower <= value <= upper`` element-wise; the message names each violation."""
    bad = [i for i in range(value.size) if not lower[i] <= value[i] <= upper[i]]
    if bad:
        parts = ", ".join(
            f"{labels} {i + 1} = {value[i]:.4g} outside [{lower[i]:.4g}, {upper[i]:.4g}]"
            for i in bad
        )
        raise ArgumentError(name, "values inside the limits", parts)
    return value


def writable_file(output: Path) -> os.stat_result | None:
    """Check that a file can be written at ``output``; its status, or None if it is new.

    Raises:
        CosmosError: the path cannot be looked at, it is a folder, or (for a new file) its
            folder is missing or not writable.
    """
    try:
        status = output.stat()
    except FileNotFoundError:
        folder = output.parent
        if not folder.is_dir():
            raise CosmosError(f"cannot write '{output}': there is no folder '{folder}'") from None
        if not os.access(folder, os.W_OK | os.X_OK):
            raise CosmosError(f"cannot write '{output}': the folder '{folder}' is not "
                              "writable") from None
        return None
    except OSError as error:
        raise CosmosError(f"cannot write '{output}': {error.strerror or error}") from None
    if stat.S_ISDIR(status.st_mode):
        raise CosmosError(f"cannot write '{output}': it is a folder")
    return status
