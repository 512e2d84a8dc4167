"""Small validation helpers shared by the controller blocks.

Every constructor check raises :class:`ValueError` naming the parameter and
the offending value, so that a bad configuration is found by reading the
message alone.
"""
from __future__ import annotations

import math
from typing import Sequence


def finite(name: str, value) -> float:
    """Return ``value`` as a float, or raise if it is not a finite number."""
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return v


def positive(name: str, value) -> float:
    """Return ``value`` as a float, or raise unless it is finite and > 0."""
    v = finite(name, value)
    if v <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return v


def nonnegative(name: str, value) -> float:
    """Return ``value`` as a float, or raise unless it is finite and >= 0."""
    v = finite(name, value)
    if v < 0.0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return v


def choice(name: str, value, allowed: Sequence[str]) -> str:
    """Return ``value`` if it is one of ``allowed``, else raise."""
    if value not in allowed:
        raise ValueError(f"{name} must be one of {list(allowed)}, got {value!r}")
    return value


def bad_input(block: str, ports: Sequence[str], values: Sequence[float]) -> ValueError:
    """Build the error for a non-finite block input (called only on failure).

    ``step`` methods check finiteness with one cheap ``math.isfinite`` on a sum;
    only when that fails is this slower diagnosis run to name the port.
    """
    for port, value in zip(ports, values):
        try:
            ok = math.isfinite(value)
        except TypeError:
            ok = False
        if not ok:
            return ValueError(f"{block}: input {port} must be finite, got {value!r}")
    return ValueError(f"{block}: non-finite intermediate value from inputs "
                      f"{dict(zip(ports, values))!r}")
