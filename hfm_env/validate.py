"""Input validation shared by the public functions of :mod:`hfm_env`.

Every check raises :class:`ValueError` whose message names the argument, the
offending value and the allowed range, so a user can fix the call at once.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def _short(value: Any) -> str:
    """Compact repr of a (possibly large) array for error messages, e.g. ``[0, 1.5, nan]``."""
    return np.array2string(
        np.asarray(value), threshold=12, separator=", ", formatter={"float_kind": lambda v: f"{v:.6g}"}
    )


def as_vectors(x: Any, name: str, dim: int = 3) -> np.ndarray:
    """Convert ``x`` to a float array of shape ``(dim,)`` or ``(N, dim)``.

    Parameters
    ----------
    x : array_like
        One vector of length ``dim`` or a batch of shape ``(N, dim)``.
    name : str
        Argument name used in error messages.
    dim : int
        Required length of the last axis.

    Returns
    -------
    numpy.ndarray
        Float64 array with the same shape as ``x``.

    Raises
    ------
    ValueError
        If ``x`` is not numeric, has the wrong shape, or holds NaN/inf.
    """
    try:
        arr = np.asarray(x)
        if arr.dtype.kind not in "biufO":  # numpy would parse "1.5" and drop imaginary parts
            raise TypeError(f"dtype {arr.dtype}")
        arr = arr.astype(float, copy=False)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"{name} must be numeric with shape ({dim},) or (N, {dim}); got {x!r}") from exc
    if arr.ndim not in (1, 2) or arr.shape[-1] != dim:
        raise ValueError(f"{name} must have shape ({dim},) or (N, {dim}); got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite; got {_short(arr)}")
    return arr


def check_within(
    x: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    name: str,
    unit: str,
    tol: float = 1e-9,
) -> None:
    """Raise if any component of ``x`` lies outside ``[lo - tol, hi + tol]``.

    Parameters
    ----------
    x : numpy.ndarray
        Shape ``(d,)`` or ``(N, d)``.
    lo, hi : numpy.ndarray
        Bounds of shape ``(d,)``.
    name : str
        Argument name used in the message.
    unit : str
        Unit of the values, e.g. ``"rad"``.
    tol : float
        Tolerance on the bounds, in the unit of ``x``.

    Raises
    ------
    ValueError
        Naming the first offending row, its value and the allowed range.
    """
    bad = (x < lo - tol) | (x > hi + tol)
    if np.any(bad):
        rows = np.atleast_2d(x)
        row = int(np.argmax(np.any(np.atleast_2d(bad), axis=-1)))
        where = f"{name}[{row}]" if x.ndim == 2 else name
        ranges = ", ".join(f"[{a:.6g}, {b:.6g}]" for a, b in zip(lo, hi, strict=True))
        raise ValueError(f"{where} = {_short(rows[row])} {unit} is outside the allowed range ({ranges}) {unit}")


def positive_scalar(x: Any, name: str, unit: str) -> float:
    """Return ``x`` as a float, raising unless it is finite and > 0.

    Parameters
    ----------
    x : float
        The value to check.
    name : str
        Argument name used in the message.
    unit : str
        Unit of the value, used in the message.

    Returns
    -------
    float
    """
    try:
        if isinstance(x, str | bytes):
            raise TypeError("a string is not a number")
        val = float(x)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"{name} must be a number in (0, inf) {unit}; got {x!r}") from exc
    if not np.isfinite(val) or val <= 0.0:
        raise ValueError(f"{name} must be in (0, inf) {unit}; got {val!r}")
    return val


def positive_array(x: Any, name: str, unit: str) -> np.ndarray:
    """Return ``x`` (a number or an array of numbers) as a float array, raising unless all are finite and > 0.

    Parameters
    ----------
    x : float or array_like
        The value(s) to check.
    name : str
        Argument name used in the message.
    unit : str
        Unit of the values, used in the message.

    Returns
    -------
    numpy.ndarray
        Same shape as ``x`` (0-d for a number).
    """
    try:
        arr = np.asarray(x)
        if arr.dtype.kind not in "biufO":
            raise TypeError(f"dtype {arr.dtype}")
        arr = arr.astype(float, copy=False)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"{name} must be in (0, inf) {unit}; got {x!r}") from exc
    if arr.size == 0 or not (np.isfinite(arr).all() and (arr > 0.0).all()):
        raise ValueError(f"{name} must be in (0, inf) {unit}; got {x!r}")
    return arr


def count(n: Any, name: str = "n") -> int:
    """Return ``n`` as a positive int, raising :class:`ValueError` otherwise."""
    return integer_in(n, name, 1)


def integer_in(n: Any, name: str, lo: int, hi: int | None = None) -> int:
    """Return ``n`` as an int, raising :class:`ValueError` unless it is an integer in ``[lo, hi]``.

    Parameters
    ----------
    n : int or numpy.integer
        The value to check (``bool`` is refused: ``True`` is not a count).
    name : str
        Argument name used in the message.
    lo : int
        Smallest allowed value.
    hi : int, optional
        Largest allowed value; default: no upper bound.

    Returns
    -------
    int
    """
    if isinstance(n, bool | np.bool_) or not isinstance(n, int | np.integer) or n < lo or (hi is not None and n > hi):
        raise ValueError(f"{name} must be an integer in [{lo}, {'inf)' if hi is None else f'{hi}]'}; got {n!r}")
    return int(n)
