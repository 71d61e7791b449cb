"""One check for every field of a frozen config: its annotated type, then its allowed range.

    RULES = {"beta": validate.at_least(0), "mode": validate.one_of(MODES)}

    def __post_init__(self):
        validate.check_fields(self, RULES)

``check_fields`` reads the type of every field from the dataclass annotations, so a field added
later is type-checked without a new line of code; ``rules`` add what the type cannot say (a
range, a set of choices, a sentence with visible characters). A failure is one
``ConfigError`` naming the field, the value and everything the field allows::

    RewardZeroConfig.beta='0.1': must be a finite number >= 0

Values are normalised as they pass: an int in a float field becomes a float, a NumPy scalar a
Python one, a list in a tuple field a tuple (configs stay hashable and JSON-able). Floats must
be finite. ``check_rules_cover`` lists the fields a rule table leaves out (tests keep every
config's table complete, so a new numeric field needs a stated range).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import os
import types
import typing
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np

from rzjax.errors import UserError

__all__ = ["ANY", "ORDERED", "SENTENCE", "ConfigError", "ConfigTypeError", "Rule", "above",
           "at_least", "between", "check_fields", "check_known", "check_rules_cover",
           "describe_type", "each", "fail", "field_names", "is_sentence", "one_of",
           "ordered_pair", "writable_folder"]


class ConfigError(UserError, ValueError):
    """A config field holds a value it does not allow (the message names field, value, rule)."""


class ConfigTypeError(ConfigError, TypeError):
    """A config field holds a value of the wrong type (also a ``TypeError``)."""


@dataclasses.dataclass(frozen=True)
class Rule:
    """What a field allows beyond its type: ``test(value)`` and the words for it."""

    text: str
    test: Callable[[Any], bool]
    elementwise: bool = False  # applied to each element of a tuple field


def _num(x: float) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


def at_least(lo: float) -> Rule:
    """``value >= lo``."""
    return Rule(f">= {_num(lo)}", lambda v: v >= lo)


def above(lo: float) -> Rule:
    """``value > lo``."""
    return Rule(f"> {_num(lo)}", lambda v: v > lo)


def between(lo: float, hi: float, hint: str = "") -> Rule:
    """``lo <= value <= hi`` (``hint`` says why, after the range)."""
    return Rule(f"in [{_num(lo)}, {_num(hi)}]{' (' + hint + ')' if hint else ''}",
                lambda v: lo <= v <= hi)


def one_of(options: Iterable[Any]) -> Rule:
    """``value in options``."""
    options = tuple(options)
    return Rule(f"one of {', '.join(repr(o) for o in options)}", lambda v: v in options)


def each(rule: Rule) -> Rule:
    """``rule`` for every element of a tuple field."""
    return Rule(f", each {rule.text}", rule.test, elementwise=True)


def is_sentence(text: Any) -> bool:
    """Whether ``text`` is a string with at least one visible character (not only spaces or
    control characters, which a tokenizer turns into the empty sentence)."""
    return isinstance(text, str) and any(c.isprintable() and not c.isspace() for c in text)


# Any value of the field's type (a stated "no range": tables cover every field, see module doc).
ANY = Rule("", lambda v: True)
SENTENCE = Rule("a non-empty sentence (at least one visible character)", is_sentence)


def ordered_pair(v: tuple) -> bool:
    """``(low, high)`` with ``low <= high``."""
    return len(v) == 2 and v[0] <= v[1]


ORDERED = Rule("(low, high) with low <= high", ordered_pair)


# --- types ---------------------------------------------------------------------------------

def _is_union(tp) -> bool:
    return typing.get_origin(tp) in (typing.Union, types.UnionType)


def _article(word: str) -> str:
    return f"an {word}" if word[:1] in "aeiouAEIOU" else f"a {word}"


def describe_type(tp) -> str:
    """Words for an annotation ("an int", "None or a finite number", "a tuple of strings")."""
    if tp is type(None):
        return "None"
    if tp is bool:
        return "a bool (True or False)"
    if tp is int:
        return "an int"
    if tp is float:
        return "a finite number"
    if tp is str:
        return "a string"
    if tp is Any:
        return "any value"
    if _is_union(tp):
        args = sorted(typing.get_args(tp), key=lambda a: a is not type(None))
        return " or ".join(describe_type(a) for a in args)
    if typing.get_origin(tp) is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a tuple of {_plural(args[0])}"
        if len(set(args)) == 1:
            return f"a tuple of {len(args)} {_plural(args[0])}"
        return f"a tuple ({', '.join(describe_type(a) for a in args)})"
    if isinstance(tp, type):
        return _article(tp.__name__)
    return str(tp)


def _plural(tp) -> str:
    words = {int: "ints", float: "finite numbers", str: "strings", bool: "bools"}
    return words.get(tp, f"({describe_type(tp)})")


_NO = object()  # "does not match"


def _coerce(value, tp):
    """``value`` normalised to ``tp``, or ``_NO``."""
    if tp is Any:
        return value
    if tp is type(None):
        return value if value is None else _NO
    if _is_union(tp):
        for arg in sorted(typing.get_args(tp), key=lambda a: a is not type(None)):
            out = _coerce(value, arg)
            if out is not _NO:
                return out
        return _NO
    if tp is bool:
        return bool(value) if _is_bool(value) else _NO
    if tp is int:
        ok = isinstance(value, numbers.Integral) and not _is_bool(value)
        return int(value) if ok else _NO
    if tp is float:
        if not isinstance(value, numbers.Real) or _is_bool(value):
            return _NO
        value = float(value)
        return value if math.isfinite(value) else _NO
    if tp is str:
        return value if isinstance(value, str) else _NO
    if typing.get_origin(tp) is tuple:
        if not isinstance(value, tuple | list):
            return _NO
        args = typing.get_args(tp)
        kinds = [args[0]] * len(value) if len(args) == 2 and args[1] is Ellipsis else list(args)
        if len(kinds) != len(value):
            return _NO
        out = tuple(_coerce(v, k) for v, k in zip(value, kinds, strict=True))
        return _NO if any(o is _NO for o in out) else out
    origin = typing.get_origin(tp) or tp
    if origin in (Callable, typing.Callable) or getattr(origin, "__name__", "") == "Callable":
        return value if callable(value) else _NO
    if isinstance(origin, type):
        return value if isinstance(value, origin) else _NO
    return value  # an annotation this checker does not model: left to the caller


def _is_bool(value) -> bool:
    return isinstance(value, bool | np.bool_)


@functools.cache
def _hints(cls: type, extra: tuple[tuple[str, Any], ...] = ()) -> dict[str, Any]:
    # localns: names a module imports only under TYPE_CHECKING; the rest from each class's module
    return typing.get_type_hints(cls, localns=dict(extra))


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def fail(obj: Any, name: str, allowed: str, error: type[ConfigError] = None) -> typing.NoReturn:
    """Raise the one-line error for field ``name`` of ``obj``: ``Cls.name=value: allowed``."""
    error = error or ConfigError
    value = getattr(obj, name)
    raise error(f"{type(obj).__name__}.{name}={_short(value)}: {allowed}")


def check_fields(obj: Any, rules: Mapping[str, Rule | tuple[Rule, ...]] | None = None, *,
                 namespace: Mapping[str, Any] | None = None) -> None:
    """Check every dataclass field of ``obj`` against its annotation and ``rules``; normalise.

    ``namespace`` resolves annotation names the class's module imports only for type
    checkers. A rule naming no field of ``obj`` is a programming error (``KeyError``).
    """
    rules = dict(rules or {})
    fields = {f.name for f in dataclasses.fields(obj)}
    unknown = sorted(set(rules) - fields)
    if unknown:
        raise KeyError(f"rules for unknown fields of {type(obj).__name__}: {unknown}")
    hints = _hints(type(obj), tuple(sorted((namespace or {}).items())))
    for f in dataclasses.fields(obj):
        tp = hints.get(f.name, Any)
        value = getattr(obj, f.name)
        field_rules = rules.get(f.name, ())
        field_rules = (field_rules,) if isinstance(field_rules, Rule) else tuple(field_rules)
        allowed = _allowed(tp, field_rules)
        normal = _coerce(value, tp)
        if normal is _NO:
            fail(obj, f.name, allowed, ConfigTypeError)
        if normal is not value:
            object.__setattr__(obj, f.name, normal)
        if normal is None:
            continue  # rules speak of the non-None values of an optional field
        for rule in field_rules:
            items = normal if rule.elementwise else (normal,)
            if not all(rule.test(v) for v in items):
                fail(obj, f.name, allowed)


def _allowed(tp, rules: tuple[Rule, ...]) -> str:
    texts = [r.text for r in rules if r.text]
    choice = [r.text for r in rules if r.text.startswith("one of")]
    if choice:
        return "must be " + choice[0]
    text = describe_type(tp)
    for t in texts:
        text += t if t.startswith(",") else " " + t
    return "must be " + text


def check_known(names: Iterable[str], valid: Iterable[str], what: str, where: str = "") -> None:
    """Raise ValueError ``unknown <what> [...]<where>; valid: a, b`` for `names` not in `valid`
    (every keyword-override and config-key check in rzjax)."""
    valid = set(valid)
    unknown = sorted(set(names) - valid)
    if unknown:
        raise ValueError(f"unknown {what} {unknown}{where}; valid: {', '.join(sorted(valid))}")


def field_names(cls: type) -> set[str]:
    """The field names of dataclass `cls`."""
    return {f.name for f in dataclasses.fields(cls)}


def check_rules_cover(cls: type, rules: Mapping[str, Any],
                      namespace: Mapping[str, Any] | None = None) -> list[str]:
    """Fields of ``cls`` whose values have a range the table leaves unstated (numbers, strings
    and tuples of them; bools and config classes need none)."""
    hints = _hints(cls, tuple(sorted((namespace or {}).items())))

    def needs_rule(tp) -> bool:
        if _is_union(tp):
            return any(needs_rule(a) for a in typing.get_args(tp))
        if typing.get_origin(tp) is tuple:
            return any(needs_rule(a) for a in typing.get_args(tp) if a is not Ellipsis)
        return tp in (int, float, str)

    return sorted(f.name for f in dataclasses.fields(cls)
                  if needs_rule(hints.get(f.name, Any)) and f.name not in rules)


def writable_folder(path: str | os.PathLike, what: str) -> None:
    """Raise ``ConfigError`` unless ``path`` is a folder, or can be made one, that is writable.

    Nothing is created: the nearest existing ancestor must be a writable folder (a path under
    a regular file, or a file itself, is refused at once, not when the first file is written).
    """
    path = os.path.abspath(os.fspath(path))
    if os.path.exists(path) and not os.path.isdir(path):
        raise ConfigError(f"{what} {path} is a file; pass a folder path")
    probe = path
    while not os.path.exists(probe):
        parent = os.path.dirname(probe)
        if parent == probe:
            break
        probe = parent
    if not os.path.isdir(probe):
        raise ConfigError(f"{what} {path}: {probe} is a file, so no folder can be made there; "
                          "pass a folder path")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ConfigError(f"{what} {path}: {probe} is not writable; pass a folder you can write")
