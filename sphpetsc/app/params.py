"""Case parameters with units, meaning and valid values, checked on every call of ``setup``.

A case file declares its parameters next to ``setup``::

    from sphpetsc.app.params import Param, parameters

    @parameters(
        dx=Param("m", "particle spacing", gt=0, le=0.3),
        t_end=Param("day", "simulated time", gt=0),
        n_out=Param("", "output times after t = 0", ge=1, integer=True),
        scheme=Param("", "second-derivative scheme", choices=("lian2021", "consistent")),
    )
    def setup(dx=0.02, t_end=5.0, n_out=10, scheme="lian2021"): ...

``python -m sphpetsc case.py -help`` lists them with unit, meaning, valid values and default,
and every call (command line or Python) refuses a bad value with one line naming the
parameter, e.g. ``--dx 0: must be > 0 (particle spacing, m)``. Numeric parameters without a
declaration are still refused when not finite.
"""

from __future__ import annotations

import functools
import inspect
import math
from dataclasses import dataclass
from typing import Any, Callable

from ..errors import InputError

__all__ = ["Param", "parameters", "check_value", "describe_parameters"]


@dataclass(frozen=True)
class Param:
    """One case parameter: unit, meaning and valid values.

    ``gt/ge/lt/le`` bound a number, ``integer`` asks for a whole number, ``choices`` lists the
    valid strings, ``check`` is a predicate with ``valid`` its description, and ``finite``
    (default) refuses inf/nan.
    """

    unit: str = ""
    help: str = ""
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    integer: bool = False
    choices: tuple | None = None
    finite: bool = True
    check: Callable[[Any], bool] | None = None
    valid: str = ""
    optional: bool = False

    def valid_text(self) -> str:
        if self.valid:
            return self.valid
        if self.choices:
            return " | ".join(map(str, self.choices))
        parts = []
        for op, v in (("> ", self.gt), (">= ", self.ge), ("< ", self.lt), ("<= ", self.le)):
            if v is not None:
                parts.append(f"{op}{v:g}")
        kind = "an integer" if self.integer else ("a finite number" if self.finite else "")
        text = ", ".join(([kind] if kind else []) + parts) or "any"
        return text + (" (or None: the solver's default)" if self.optional else "")


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def check_value(name: str, value: Any, spec: Param | None) -> None:
    """Raise :class:`InputError` (one line) if ``value`` is not valid for parameter ``name``."""
    what = f"{_flag(name)} {value!r}" if not isinstance(value, (int, float)) else \
        f"{_flag(name)} {value:g}" if isinstance(value, float) else f"{_flag(name)} {value}"
    about = f" ({spec.help}{', ' + spec.unit if spec.unit else ''})" if spec and spec.help else ""
    if value is None and spec is not None and spec.optional:
        return
    is_number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if is_number and (spec is None or spec.finite) and not math.isfinite(value):
        raise InputError(f"{what}: must be finite{about}")
    if spec is None:
        return
    if spec.choices is not None:
        if value not in spec.choices:
            raise InputError(f"{what}: valid values are {' | '.join(map(str, spec.choices))}"
                             f"{about}")
        return
    if spec.integer and not (is_number and float(value).is_integer()):
        raise InputError(f"{what}: must be an integer{about}")
    bounds = (("gt", lambda v, b: v > b, ">"), ("ge", lambda v, b: v >= b, ">="),
              ("lt", lambda v, b: v < b, "<"), ("le", lambda v, b: v <= b, "<="))
    for attr, ok, sym in bounds:
        bound = getattr(spec, attr)
        if bound is not None:
            if not is_number:
                raise InputError(f"{what}: must be a number{about}")
            if not ok(value, bound):
                raise InputError(f"{what}: must be {sym} {bound:g}{about}")
    if spec.check is not None and not spec.check(value):
        raise InputError(f"{what}: valid: {spec.valid_text()}{about}")


def parameters(**specs: Param) -> Callable:
    """Decorate ``setup``: declare its parameters and check them on every call."""

    def deco(setup: Callable) -> Callable:
        sig = inspect.signature(setup)
        unknown = set(specs) - set(sig.parameters)
        if unknown:
            raise TypeError(f"@parameters names unknown setup arguments: {sorted(unknown)}")

        @functools.wraps(setup)
        def checked(*args, **kwargs):
            bound = sig.bind(*args, **kwargs)
            bound.apply_defaults()
            for name, value in bound.arguments.items():
                check_value(name, value, specs.get(name))
            return setup(*bound.args, **bound.kwargs)

        checked.parameters = dict(specs)
        return checked

    return deco


def describe_parameters(setup: Callable) -> list[tuple[str, str]]:
    """(flag with default, description) lines for ``-help``."""
    specs = getattr(setup, "parameters", {})
    out = []
    for name, par in inspect.signature(setup).parameters.items():
        if par.kind not in (par.KEYWORD_ONLY, par.POSITIONAL_OR_KEYWORD):
            continue
        default = None if par.default is inspect.Parameter.empty else par.default
        spec = specs.get(name)
        if spec is None:
            text = f"case parameter (default {default!r})"
        else:
            unit = f" [{spec.unit}]" if spec.unit else ""
            text = f"{spec.help}{unit}; valid: {spec.valid_text()}; default {default!r}"
        out.append((f"{_flag(name)} VALUE", text))
    return out
