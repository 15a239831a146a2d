"""Scene parameters: name, default, unit, allowed range, meaning; validated before any work."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any


class ParameterError(ValueError):
    """A parameter has a bad name or a value outside its allowed range."""


@dataclass(frozen=True)
class Param:
    """One scene parameter.

    Attributes:
        name: the name ``--set`` takes (snake_case).
        default: default value (its type sets the parameter's type: float, int, str, bool).
        unit: SI unit, or "-" for dimensionless.
        help: meaning, one line.
        low, high: bounds for numbers (None = unbounded).
        low_open, high_open: True if the bound itself is excluded.
        choices: allowed values for strings (or numbers).
        kind: "float", "int", "str", "bool"; inferred from the default if empty.
    """

    name: str
    default: Any
    unit: str
    help: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple | None = None
    kind: str = ""

    @property
    def type_name(self) -> str:
        if self.kind:
            return self.kind
        if isinstance(self.default, bool):
            return "bool"
        if isinstance(self.default, int):
            return "int"
        if isinstance(self.default, float):
            return "float"
        return "str"

    def range_text(self) -> str:
        if self.choices is not None:
            return "{" + ", ".join(str(c) for c in self.choices) + "}"
        if self.type_name == "bool":
            return "{true, false}"
        if self.low is None and self.high is None:
            return "any"
        lo = "-inf" if self.low is None else f"{self.low:g}"
        hi = "inf" if self.high is None else f"{self.high:g}"
        lb = "(" if (self.low is None or self.low_open) else "["
        hb = ")" if (self.high is None or self.high_open) else "]"
        return f"{lb}{lo}, {hi}{hb}"

    def convert(self, value: Any) -> Any:
        """Convert a value (possibly a string from the command line) to the parameter's type."""
        t = self.type_name
        try:
            if t == "bool":
                if isinstance(value, str):
                    v = value.strip().lower()
                    if v in ("1", "true", "yes", "on"):
                        return True
                    if v in ("0", "false", "no", "off"):
                        return False
                    raise ValueError(value)
                return bool(value)
            if t == "int":
                if isinstance(value, float) and not value.is_integer():
                    raise ValueError(value)
                return int(value)
            if t == "float":
                return float(value)
            return str(value)
        except (TypeError, ValueError):
            raise ParameterError(
                f"parameter '{self.name}' = {value!r} is not a valid {t}; "
                f"allowed: {self.range_text()} ({self.help})"
            ) from None

    def validate(self, value: Any) -> Any:
        """Convert and range-check; raise ParameterError naming the parameter, value and range."""
        v = self.convert(value)
        bad = False
        if self.choices is not None:
            bad = v not in self.choices
        elif self.type_name in ("float", "int"):
            if isinstance(v, float) and not math.isfinite(v):
                bad = True
            if self.low is not None and (v < self.low or (self.low_open and v == self.low)):
                bad = True
            if self.high is not None and (v > self.high or (self.high_open and v == self.high)):
                bad = True
        if bad:
            raise ParameterError(
                f"parameter '{self.name}' = {value!r} is outside the allowed range "
                f"{self.range_text()} {self.unit} ({self.help})"
            )
        return v


def resolve(params: list[Param], overrides: dict[str, Any]) -> dict[str, Any]:
    """Defaults updated with overrides; every name known, every value in range.

    Raises:
        ParameterError: an unknown name (listing the known ones) or a value out of range.
        ValueError: a name declared twice (a scene's own error: the later one would hide
            the earlier from the overrides but not from the listing).
    """
    by_name = {p.name: p for p in params}
    if len(by_name) != len(params):
        names = [p.name for p in params]
        twice = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"parameter(s) {', '.join(repr(n) for n in twice)} declared twice")
    unknown = [k for k in overrides if k not in by_name]
    if unknown:
        raise ParameterError(
            f"unknown parameter(s) {', '.join(repr(u) for u in unknown)}; "
            f"known: {', '.join(sorted(by_name))}"
        )
    values = {}
    for p in params:
        raw = overrides.get(p.name, p.default)
        values[p.name] = p.validate(raw)
    return values


def describe(params: list[Param]) -> str:
    """One line per parameter: name, default, unit, allowed range, meaning."""
    w = max(len(p.name) for p in params)
    lines = []
    for p in params:
        d = p.default
        ds = f"{d:g}" if isinstance(d, float) else str(d)
        lines.append(
            f"{p.name:<{w}}  default={ds:<10} unit={p.unit:<8} range={p.range_text():<22} {p.help}"
        )
    return "\n".join(lines)
