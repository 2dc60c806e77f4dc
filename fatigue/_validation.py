"""Input checks shared by the fatigue package, and a pydantic-friendly float-array type.

Every check raises ``ValueError`` whose message starts with the parameter name, so that a caller
(or the HTTP service, through pydantic, whose ``ValidationError`` is a ``ValueError``) can tell
the user which field is wrong and why.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Annotated, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import BeforeValidator, PlainSerializer, PlainValidator, WithJsonSchema

__all__ = [
    "FloatArray",
    "FloatMatrix",
    "as_float_1d",
    "check_at_least",
    "check_finite",
    "check_open_unit",
    "check_positive",
]


def check_finite(name: str, value: Any) -> float:
    """Return ``value`` as a float; raise ``ValueError`` if it is not a finite real number."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ValueError(f"{name}: expected a real number, got {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise ValueError(f"{name}: must be finite, got {out!r}")
    return out


def check_positive(name: str, value: Any) -> float:
    """Finite and strictly positive."""
    out = check_finite(name, value)
    if out <= 0.0:
        raise ValueError(f"{name}: must be > 0, got {out!r}")
    return out


def check_at_least(name: str, value: Any, minimum: float) -> float:
    """Finite and ``>= minimum``."""
    out = check_finite(name, value)
    if out < minimum:
        raise ValueError(f"{name}: must be >= {minimum:g}, got {out!r}")
    return out


def check_open_unit(name: str, value: Any) -> float:
    """Finite and strictly inside (0, 1) (a probability that excludes certainty)."""
    out = check_finite(name, value)
    if not 0.0 < out < 1.0:
        raise ValueError(f"{name}: must be strictly between 0 and 1, got {out!r}")
    return out


def as_float_1d(name: str, values: ArrayLike, *, allow_empty: bool = False) -> NDArray[np.float64]:
    """Convert to a 1-D float64 array; reject other shapes, NaN/inf and (by default) emptiness."""
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: not convertible to a float array ({exc})") from None
    if arr.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D array, got shape {arr.shape}")
    if arr.size == 0 and not allow_empty:
        raise ValueError(f"{name}: is empty")
    bad = ~np.isfinite(arr)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{name}: contains {int(bad.sum())} NaN or infinite value(s), first at index {i}")
    return arr


def _readonly(ndim: int) -> Callable[[Any], NDArray[np.float64]]:
    """Validator: a read-only float64 copy with ``ndim`` dimensions."""

    def validate(value: Any) -> NDArray[np.float64]:
        arr = np.array(value, dtype=np.float64)
        if arr.ndim != ndim:
            raise ValueError(f"expected a {ndim}-D array, got shape {arr.shape}")
        arr.setflags(write=False)
        return arr

    return validate


def _to_list(arr: NDArray[np.float64]) -> list[Any]:
    return list(np.asarray(arr).tolist())


#: A read-only 1-D float64 numpy array; pydantic validates it from any sequence and serialises it
#: as a list of floats (so result dataclasses can be dumped with ``pydantic.TypeAdapter``).
FloatArray = Annotated[
    NDArray[np.float64],
    PlainValidator(_readonly(1)),
    PlainSerializer(_to_list, return_type=list[float]),
    WithJsonSchema({"type": "array", "items": {"type": "number"}}),
]

#: A read-only 2-D float64 numpy array, serialised as a list of rows.
FloatMatrix = Annotated[
    NDArray[np.float64],
    PlainValidator(_readonly(2)),
    PlainSerializer(_to_list, return_type=list[list[float]]),
    WithJsonSchema({"type": "array", "items": {"type": "array", "items": {"type": "number"}}}),
]


def _null_is_inf(value: Any) -> Any:
    return math.inf if value is None else value


#: A float that may be ``inf``; pydantic's JSON dump writes ``inf`` as ``null``, so ``null`` reads
#: back as ``inf`` (a life of a passage that does no damage).
InfFloat = Annotated[float, BeforeValidator(_null_is_inf)]
