"""Declarative validation of the configuration dataclasses.

Each field declares what it accepts once, where it is defined: ``num_users: int = positive_int(20)``.
The helpers (:func:`positive_int`, :func:`probability`, :func:`flag`, :func:`choice`, ...) return a
``dataclasses.field`` whose metadata holds a :class:`Rule`; :func:`validate` walks the fields of an
instance and raises ``ValueError`` naming the class, the field, what is allowed and the bad value:
``HAPPOConfig.gamma must be a number in [0, 1], got 1.5``. A bool is never an int or a number here
(``True`` is an int in Python, never a size or a rate).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import MISSING, dataclass, field
from numbers import Integral, Real
from typing import Any

RULE = "rule"  # the metadata key of a field's rule


@dataclass(frozen=True)
class Rule:
    """What a value must be: ``allowed`` says it in words (after "must be"), ``accepts`` tests it."""

    allowed: str
    accepts: Callable[[Any], bool] = field(compare=False, repr=False)


def is_int(value) -> bool:
    """An int and not a bool."""
    return isinstance(value, int) and not isinstance(value, bool)


def is_number(value) -> bool:
    """A finite real number and not a bool."""
    return isinstance(value, Real) and not isinstance(value, bool) and math.isfinite(value)


def number_rule(
    low: float | None = None, high: float | None = None, *, low_open: bool = False, high_open: bool = False
) -> Rule:
    """A finite number within the bounds given (``low_open``: ``low`` itself excluded)."""

    def accepts(v) -> bool:
        return (
            is_number(v)
            and (low is None or (v > low if low_open else v >= low))
            and (high is None or (v < high if high_open else v <= high))
        )

    if low is not None and high is not None:
        allowed = f"a number in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
    elif low is not None:
        allowed = f"a finite number {'>' if low_open else '>='} {low:g}"
    elif high is not None:
        allowed = f"a finite number {'<' if high_open else '<='} {high:g}"
    else:
        allowed = "a finite number"
    return Rule(allowed, accepts)


def one_of(options: tuple) -> Rule:
    return Rule(f"one of {tuple(options)}", lambda v: any(isinstance(v, type(o)) and v == o for o in options))


def optional(rule: Rule) -> Rule:
    return Rule(f"None or {rule.allowed}", lambda v: v is None or rule.accepts(v))


FLAG = Rule("a bool", lambda v: isinstance(v, bool))


def is_integer(value) -> bool:
    """An integer of any kind (``int`` or a NumPy integer) and not a bool: what a function's count or
    seed argument may be (a configuration field takes a plain :func:`is_int`, which JSON writes)."""
    return isinstance(value, Integral) and not isinstance(value, bool)


def integer_at_least(minimum: int) -> Rule:
    """An integer (:func:`is_integer`) of at least ``minimum``."""
    allowed = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"
    return Rule(allowed, lambda v: is_integer(v) and v >= minimum)


def check_int(name: str, value, minimum: int) -> int:
    """``int(value)``, or ``ValueError`` naming ``name`` unless ``value`` is an integer >= ``minimum``."""
    check(name, value, integer_at_least(minimum))
    return int(value)


POSITIVE_INT = Rule("a positive int", lambda v: is_int(v) and v >= 1)
NON_NEGATIVE_INT = Rule("an int >= 0", lambda v: is_int(v) and v >= 0)
FINITE = number_rule()
POSITIVE = number_rule(0.0, low_open=True)
NON_NEGATIVE = number_rule(0.0)
PROBABILITY = number_rule(0.0, 1.0)
SIZES = Rule(
    "a tuple of positive ints", lambda v: isinstance(v, tuple) and all(POSITIVE_INT.accepts(h) for h in v)
)
NON_EMPTY_SIZES = Rule("a non-empty tuple of positive ints", lambda v: SIZES.accepts(v) and len(v) > 0)
NAMES = Rule("a tuple of str", lambda v: isinstance(v, tuple) and all(isinstance(s, str) for s in v))
LOW_HIGH = Rule(
    "a (low, high) tuple of finite numbers with 0 < low <= high",
    lambda v: isinstance(v, tuple) and len(v) == 2 and all(POSITIVE.accepts(x) for x in v) and v[0] <= v[1],
)
DICT = Rule("a dict", lambda v: isinstance(v, dict))


def checked(rule: Rule, default=MISSING, *, default_factory=MISSING) -> Any:
    """A dataclass field with ``default`` (or ``default_factory``) that :func:`validate` checks by
    ``rule``."""
    return field(default=default, default_factory=default_factory, metadata={RULE: rule})


def flag(default: bool) -> Any:
    return checked(FLAG, default)


def positive_int(default: int) -> Any:
    return checked(POSITIVE_INT, default)


def positive(default: float) -> Any:
    return checked(POSITIVE, default)


def non_negative(default: float) -> Any:
    return checked(NON_NEGATIVE, default)


def probability(default: float) -> Any:
    return checked(PROBABILITY, default)


def finite(default: float) -> Any:
    return checked(FINITE, default)


def low_high(default: tuple[float, float]) -> Any:
    return checked(LOW_HIGH, default)


def choice(default, options: tuple) -> Any:
    return checked(one_of(options), default)


def check(name: str, value, rule: Rule) -> None:
    """``ValueError`` "<name> must be <allowed>, got <value>" unless ``rule`` accepts ``value``."""
    if not rule.accepts(value):
        raise ValueError(f"{name} must be {rule.allowed}, got {value!r}")


def validate(instance) -> None:
    """Check every field of the dataclass ``instance`` that declares a rule, in field order."""
    owner = type(instance).__name__
    for f in dataclasses.fields(instance):
        if RULE in f.metadata:
            check(f"{owner}.{f.name}", getattr(instance, f.name), f.metadata[RULE])


def check_known_fields(cls, data: dict) -> None:
    """``ValueError`` naming the keys of ``data`` that are not fields of the dataclass ``cls``."""
    if not isinstance(data, dict):
        raise ValueError(f"{cls.__name__}.from_dict needs a dict, got {type(data).__name__}")
    unknown = sorted(set(data) - {f.name for f in dataclasses.fields(cls)})
    if unknown:
        raise ValueError(f"{cls.__name__} has no field(s) {unknown}")


def rules(cls) -> dict[str, Rule]:
    """Field name -> rule of the dataclass ``cls`` (fields without a rule left out)."""
    return {f.name: f.metadata[RULE] for f in dataclasses.fields(cls) if RULE in f.metadata}


def lists_to_tuples(instance, names: tuple[str, ...]) -> None:
    """Set the fields ``names`` of the frozen ``instance`` that hold lists (JSON's tuples) to tuples."""
    for name in names:
        value = getattr(instance, name)
        if isinstance(value, list):
            object.__setattr__(instance, name, tuple(value))
