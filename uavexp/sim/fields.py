"""One declaration per config field: its kind, its range or choices and its unit, from which the check, the
error message and the fuzz test's inputs (tests/test_fuzz.py) are all made.

A config dataclass declares a field with :func:`number`, :func:`integer`, :func:`choice` or :func:`flag`
instead of a bare default, and calls :func:`check_fields` in ``__post_init__``; what ties several fields
together (a range's two ends, what fits in the world) stays a hand-written check beside it. :func:`specs`
reads the declarations back, so that a new field is checked and fuzzed without another line.

Example:
    >>> from dataclasses import dataclass
    >>> @dataclass(frozen=True)
    ... class Rotor:
    ...     radius_m: float = number(0.4, gt=0, unit="m")
    ...     blades: int = integer(2, ge=1)
    ...     def __post_init__(self) -> None:
    ...         check_fields(self, "rotor")
    >>> Rotor(radius_m=-1.0)
    Traceback (most recent call last):
    ...
    ValueError: invalid rotor.radius_m=-1.0: must be > 0 (m)
    >>> specs(Rotor)["blades"].lowest
    1
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

#: The key of a field's :class:`Spec` in its dataclass field's metadata.
SPEC = "uavexp.spec"


def invalid(name: str, value: Any, valid: str) -> None:
    """Raise the one error of a bad value: ``invalid NAME=VALUE: WHAT WOULD BE VALID``."""
    raise ValueError(f"invalid {name}={value!r}: {valid}")


def finite_number(name: str, value: Any, *, integer: bool = False) -> float:
    import numpy as np

    if isinstance(value, np.integer if integer else (np.integer, np.floating)):
        value = value.item()  # numpy scalars are accepted, then checked like Python numbers
    kinds = (int,) if integer else (int, float)
    if isinstance(value, bool) or not isinstance(value, kinds):
        invalid(name, value, "expected an integer" if integer else "expected a number")
    try:
        finite = math.isfinite(value)
    except OverflowError:
        finite = False
    if not finite:
        invalid(name, value, "expected a finite number")
    return value


@dataclass(frozen=True)
class Spec:
    """What one field accepts: ``kind`` ``number``, ``integer``, ``choice`` or ``flag``; for numbers the bounds
    (``low``, exclusive when ``open_low``; ``high``, inclusive) and the unit; for a choice its ``choices``;
    ``optional``: null is valid too."""

    kind: str
    low: float | None = None
    open_low: bool = False
    high: float | None = None
    choices: tuple[Any, ...] = ()
    optional: bool = False
    unit: str = ""

    @property
    def lowest(self) -> float | None:
        """The lowest valid value of an integer field (None without a lower bound), for the fuzz test."""
        if self.low is None:
            return None
        return int(self.low) + 1 if self.open_low else math.ceil(self.low)

    def range_text(self) -> str:
        unit = f" ({self.unit})" if self.unit else ""
        if self.high is None:
            kind = "an integer " if self.kind == "integer" else ""
            return f"must be {kind}{'>' if self.open_low else '>='} {self.low:g}{unit}"
        left = "(" if self.open_low else "["
        return f"must be in {left}{self.low:g}, {self.high:g}]{unit}"

    def check(self, name: str, value: Any) -> None:
        """ValueError naming ``name`` when ``value`` is not what the field accepts."""
        if value is None and self.optional:
            return
        if self.kind == "flag":
            if not isinstance(value, bool):
                invalid(name, value, "expected true or false")
        elif self.kind == "choice":
            if value not in self.choices:
                invalid(name, value, f"valid values are {', '.join(map(str, self.choices))}")
        else:
            v = finite_number(name, value, integer=self.kind == "integer")
            below = self.low is not None and (v <= self.low if self.open_low else v < self.low)
            if below or (self.high is not None and v > self.high):
                invalid(name, value, self.range_text())


def _field(default: Any, spec: Spec) -> Any:
    return dataclasses.field(default=default, metadata={SPEC: spec})


def number(
    default: float | None,
    *,
    gt: float | None = None,
    ge: float | None = None,
    le: float | None = None,
    unit: str = "",
    optional: bool = False,
) -> Any:
    """A number field: ``> gt`` or ``>= ge``, ``<= le``; ``optional``: null too."""
    low = gt if gt is not None else ge
    return _field(default, Spec("number", low=low, open_low=gt is not None, high=le, optional=optional, unit=unit))


def integer(default: int | None, *, ge: int | None = None, gt: int | None = None, optional: bool = False) -> Any:
    """An integer field: ``>= ge`` or ``> gt``; ``optional``: null too."""
    low = gt if gt is not None else ge
    return _field(default, Spec("integer", low=low, open_low=gt is not None, optional=optional))


def choice(default: str, choices: Sequence[str]) -> Any:
    """A field of one of ``choices``."""
    return _field(default, Spec("choice", choices=tuple(choices)))


def flag(default: bool) -> Any:
    """A true-or-false field."""
    return _field(default, Spec("flag"))


def specs(cls: type) -> dict[str, Spec]:
    """The declared fields of dataclass ``cls`` and their specs, in the class's order."""
    return {f.name: f.metadata[SPEC] for f in dataclasses.fields(cls) if SPEC in f.metadata}


def check_fields(obj: Any, group: str) -> None:
    """Check every declared field of ``obj``; the error names ``group.field``."""
    for name, spec in specs(type(obj)).items():
        spec.check(f"{group}.{name}" if group else name, getattr(obj, name))
