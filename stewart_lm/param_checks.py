"""The checks every parameter section makes: a value in its range, or one of its choices; else a ParameterError
naming the parameter and what is allowed."""

from __future__ import annotations

import math


class ParameterError(ValueError):
    """A parameter is missing, of the wrong type, or out of its allowed range."""


def check_choice(name: str, value: object, allowed: tuple) -> None:
    if value not in allowed:
        raise ParameterError(f"parameter '{name}' = {value!r}; allowed {', '.join(map(str, allowed))}")


def check_range(name: str, value: float, low: float, high: float, *, low_open: bool = False) -> None:
    ok = math.isfinite(value) and (value > low if low_open else value >= low) and value <= high
    if not ok:
        bracket = "(" if low_open else "["
        raise ParameterError(f"parameter '{name}' = {value!r} is out of range; allowed {bracket}{low}, {high}]")
