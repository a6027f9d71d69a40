"""Variables of an FMU's model description, typed: what kind of value each holds and which are allowed.

FMI 2.0 has Real, Integer, Enumeration, Boolean and String; FMI 3.0 has Float32/64, Int8..UInt64,
Enumeration, Boolean, String, Binary and Clock. pyco maps each onto one of five value kinds
(``float``, ``int``, ``bool``, ``str``, ``bytes``) and checks every value written to an FMU
against that kind and the declared ``min``/``max`` (the integer types' own ranges for FMI 3.0,
the items for an enumeration): a value the FMU would reject, or silently truncate, is refused
here with a message naming the variable, its type and what it accepts.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

__all__ = ["Variable", "VariableValueError", "KIND", "variable_from_fmpy"]


class VariableValueError(ValueError):
    """A value that does not fit a variable (wrong kind, outside min/max, not an enumeration item)."""


class InexactIntegerError(VariableValueError):
    """A float beyond 2**53 for an integer variable: which integer it stands for is lost (a lockstep
    batch carries block numbers as float64, so there it is the batch's limit, not the run's value)."""


# value kind of every FMI 2.0 / 3.0 scalar type
KIND = {
    "Real": "float", "Float64": "float", "Float32": "float",
    "Integer": "int", "Enumeration": "int",
    "Int8": "int", "UInt8": "int", "Int16": "int", "UInt16": "int",
    "Int32": "int", "UInt32": "int", "Int64": "int", "UInt64": "int",
    "Boolean": "bool", "String": "str", "Binary": "bytes", "Clock": "clock",
}

# the integer types' own ranges: a value outside would wrap around in the C call
_FLOAT32_MAX = float(np.finfo(np.float32).max)  # 3.4028234663852886e38
_FLOAT32_OVERFLOW = 2.0 ** 128 - 2.0 ** 103  # from here on a float64 rounds to float32 inf (below: to at most max)
_INT_RANGE = {
    "Integer": (-2**31, 2**31 - 1), "Int32": (-2**31, 2**31 - 1), "UInt32": (0, 2**32 - 1),
    "Int8": (-2**7, 2**7 - 1), "UInt8": (0, 2**8 - 1), "Int16": (-2**15, 2**15 - 1), "UInt16": (0, 2**16 - 1),
    "Int64": (-2**63, 2**63 - 1), "UInt64": (0, 2**64 - 1), "Enumeration": (-2**63, 2**63 - 1),
}

# pandas column types of recorded signals, per kind
DTYPE = {"float": "float64", "int": "int64", "bool": "bool", "str": "object", "bytes": "object"}


def _num(text, kind: str):
    if text is None or text == "":
        return None
    try:
        return int(text) if kind == "int" else float(text)
    except (TypeError, ValueError):
        return None


# what a refusal of a float beyond 2**53 for an integer advises (pyco.batch, which made the float, says otherwise)
INEXACT_ADVICE = ": pass a Python int"

# what a range refusal advises, for callers that have no such option to offer (pyco tune's studies)
RANGE_ADVICE = " (pass allow_out_of_range / --allow-out-of-range to set it anyway)"


@dataclass(frozen=True)
class Variable:
    """One scalar variable of the model description.

    Attributes
    ----------
    type:
        The FMI type name (``Real``, ``Integer``, ... ``Float32``, ``UInt16``, ...).
    min, max:
        The declared range (from the variable or its declared type), ``None`` where not declared.
    items:
        An enumeration's items as ``(name, value)`` pairs.
    dimensions:
        Number of array dimensions (FMI 3.0); 0 for a scalar.
    clocked:
        The variable belongs to a clock (FMI 3.0).
    initial:
        ``exact``, ``approx`` or ``calculated`` (the model description's, or the standard's default
        for the causality and variability); ``None`` where the standard has none (the independent
        variable).
    """

    name: str
    value_reference: int
    type: str
    causality: str
    variability: str
    unit: str | None
    start: float | str | None
    description: str | None
    min: float | int | None = None
    max: float | int | None = None
    declared_type: str | None = None
    items: tuple[tuple[str, int], ...] = ()
    dimensions: int = 0
    clocked: bool = False
    initial: str | None = None

    @property
    def settable_at_start(self) -> bool:
        """Whether the FMU takes a start value for it before initialization (as pyco sets them): an
        input, or a non-constant variable whose start is ``exact`` or ``approx`` (parameters are
        exact). Not an output or local the model calculates, a calculated parameter, a constant, time."""
        return self.causality == "input" or (self.variability != "constant" and self.initial in ("exact", "approx")
                                             and self.causality != "independent")

    @property
    def kind(self) -> str:
        """``float``, ``int``, ``bool``, ``str``, ``bytes`` or ``clock``."""
        return KIND.get(self.type, "unsupported")

    @property
    def dtype(self) -> str:
        """The pandas dtype of this variable's recorded column (uint64 for UInt64: its values pass int64's)."""
        return "uint64" if self.type == "UInt64" else DTYPE.get(self.kind, "object")

    def range_text(self) -> str:
        """``[min, max]`` as declared (empty when neither is)."""
        if self.items:
            return "{" + ", ".join(f"{v}={n}" for n, v in self.items) + "}"
        if self.min is None and self.max is None:
            return ""
        lo = "" if self.min is None else f"{self.min:g}" if isinstance(self.min, float) else str(self.min)
        hi = "" if self.max is None else f"{self.max:g}" if isinstance(self.max, float) else str(self.max)
        return f"[{lo}, {hi}]"

    # -- values ----------------------------------------------------------------------------------

    def coerce(self, value, check_range: bool = True):
        """``value`` as this variable's kind, checked; raises :class:`VariableValueError`.

        Parameters
        ----------
        value:
            A Python or numpy scalar (or, for ``bytes``, a bytes object).
        check_range:
            Refuse values outside the declared ``min``/``max`` (and outside the enumeration's
            items). The integer types' own ranges are always checked: the C call would wrap.
        """
        kind = self.kind
        where = f"{self.name} ({self.type})"
        if kind == "float":
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
                raise VariableValueError(f"{where} takes a number, got {value!r}")
            v = float(value)
            if self.type == "Float32" and math.isfinite(v) and abs(v) >= _FLOAT32_OVERFLOW:
                # the C call would round it to inf: a finite value the type cannot hold
                raise VariableValueError(f"{where}: {v!r} is outside the type's range [-{_FLOAT32_MAX!r}, "
                                         f"{_FLOAT32_MAX!r}]")
        elif kind == "int":
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
                raise VariableValueError(f"{where} takes an integer, got {value!r}")
            if isinstance(value, numbers.Integral):
                v = int(value)
            elif math.isfinite(value) and float(value).is_integer():
                if abs(value) > 2 ** 53:  # a float this large stands for many integers: which one is lost
                    raise InexactIntegerError(f"{where} got the float {value!r}, beyond 2**53 where floats skip "
                                             f"integers{INEXACT_ADVICE}")
                v = int(value)
            else:
                raise VariableValueError(f"{where} takes an integer, got {value!r}: a Real value for an integer "
                                         "variable would be truncated")
            lo, hi = _INT_RANGE.get(self.type, (-math.inf, math.inf))
            if not lo <= v <= hi:
                raise VariableValueError(f"{where}: {v} is outside the type's range [{lo}, {hi}]")
        elif kind == "bool":
            if isinstance(value, (bool, np.bool_)):
                v = bool(value)
            elif isinstance(value, numbers.Real) and value in (0, 1):
                v = bool(value)
            else:
                raise VariableValueError(f"{where} takes true/false (or 1/0), got {value!r}")
        elif kind == "str":
            if not isinstance(value, str):
                raise VariableValueError(f"{where} takes a string, got {value!r}")
            v = value
        elif kind == "bytes":
            if not isinstance(value, (bytes, bytearray)):
                raise VariableValueError(f"{where} takes bytes, got {value!r}")
            v = bytes(value)
        else:
            raise VariableValueError(f"{where}: pyco cannot set variables of type {self.type}")
        if check_range and kind in ("float", "int"):
            if self.items and v not in {iv for _, iv in self.items}:
                raise VariableValueError(f"{where}: {v} is not one of its items {self.range_text()}{RANGE_ADVICE}")
            if (self.min is not None and v < self.min) or (self.max is not None and v > self.max):
                raise VariableValueError(f"{where}: {v!r} is outside its declared range {self.range_text()}{RANGE_ADVICE}")
        return v

    def parse(self, text: str, check_range: bool = True):
        """A command-line value (``3``, ``2.5``, ``true``, an enumeration item's name, any string) for this variable."""
        kind = self.kind
        s = text.strip()
        if kind == "float":
            try:
                value = float(s)
            except ValueError:
                raise VariableValueError(f"{self.name} ({self.type}) takes a number, got {text!r}") from None
        elif kind == "int":
            names = {n: v for n, v in self.items}
            if s in names:
                value = names[s]
            else:
                try:
                    value = int(s)
                except ValueError:
                    try:
                        value = float(s)
                    except ValueError:
                        extra = f" or one of {', '.join(names)}" if names else ""
                        raise VariableValueError(f"{self.name} ({self.type}) takes an integer{extra}, got {text!r}") from None
        elif kind == "bool":
            low = s.lower()
            if low in ("true", "1"):
                value = True
            elif low in ("false", "0"):
                value = False
            else:
                raise VariableValueError(f"{self.name} (Boolean) takes true or false, got {text!r}")
        elif kind == "str":
            value = text
        elif kind == "bytes":
            try:
                value = bytes.fromhex(s)
            except ValueError:
                raise VariableValueError(f"{self.name} (Binary) takes hexadecimal bytes, got {text!r}") from None
        else:
            raise VariableValueError(f"{self.name}: pyco cannot set variables of type {self.type}")
        return self.coerce(value, check_range=check_range)


def variable_from_fmpy(v) -> Variable:
    """A :class:`Variable` from one of fmpy's ``ModelVariable`` / ``ScalarVariable`` objects."""
    kind = KIND.get(v.type, "unsupported")
    dt = getattr(v, "declaredType", None)
    lo = _num(v.min, kind) if v.min is not None else (_num(getattr(dt, "min", None), kind) if dt else None)
    hi = _num(v.max, kind) if v.max is not None else (_num(getattr(dt, "max", None), kind) if dt else None)
    items: tuple = ()
    if v.type == "Enumeration" and dt is not None and getattr(dt, "items", None):
        items = tuple((it.name, int(it.value)) for it in dt.items)
    unit = getattr(v, "unit", None) or (getattr(dt, "unit", None) if dt else None)
    return Variable(v.name, v.valueReference, v.type, v.causality, v.variability, unit, v.start, v.description,
                    min=lo, max=hi, declared_type=dt.name if dt else None, items=items,
                    dimensions=len(getattr(v, "dimensions", None) or ()),
                    clocked=bool(getattr(v, "clocks", None)), initial=getattr(v, "initial", None))
