"""One override syntax for every config field: ``SCOPE.FIELD=VALUE``.

Scopes: ``ppo`` (``PPOConfig``), ``task`` (the env's frozen config, e.g. ``episode_length``)
and ``reward`` (``RewardZeroConfig``). A value is a
Python literal (``3e-4``, ``100``, ``(64, 64)``, ``None``, ``'text'``), ``true``/``false``, or
else plain text. ``python -m rzjax.train --set ppo.gae_lambda=0.95`` and bench/learning.py's
``--variant NAME:ppo.gae_lambda=0.95,reward.beta=0.5`` both parse with this module;
``check_field`` checks a value against the dataclass field it sets (name, type, tuples from
lists), so a typo or a wrong type fails before anything is built.
"""

from __future__ import annotations

import ast
import dataclasses
import types
import typing
from collections.abc import Iterable
from typing import Any

__all__ = ["SCOPES", "check_field", "parse_item", "parse_overrides", "parse_value",
           "parse_variant"]

SCOPES = ("task", "ppo", "reward")
_FORMS = "task.FIELD=VALUE, ppo.FIELD=VALUE or reward.FIELD=VALUE"


def parse_value(raw: str) -> Any:
    """``true``/``false`` (any case) as bools, a Python literal as itself, else the text."""
    text = raw.strip()
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def parse_item(item: str, flag: str = "--set") -> tuple[str, str, Any]:
    """``SCOPE.FIELD=VALUE`` -> (scope, field, value); a malformed item raises ValueError."""
    key, eq, raw = item.partition("=")
    scope, dot, field = key.strip().partition(".")
    if not (eq and dot and field and scope in SCOPES):
        raise ValueError(f"{flag} {item!r}: expected {_FORMS}")
    return scope, field, parse_value(raw)


def parse_overrides(items: Iterable[str], flag: str = "--set") -> dict[str, dict[str, Any]]:
    """``{scope: {field: value}}`` from ``SCOPE.FIELD=VALUE`` items (a later item wins)."""
    out: dict[str, dict[str, Any]] = {s: {} for s in SCOPES}
    for item in items:
        scope, field, value = parse_item(item, flag)
        out[scope][field] = value
    return out


def parse_variant(text: str) -> tuple[str, dict, dict, dict]:
    """``NAME:task.k=v,ppo.k=v,reward.k=v`` -> (name, task, PPO, RewardZeroConfig overrides)."""
    name, _, body = text.partition(":")
    parsed = parse_overrides(filter(None, (s.strip() for s in body.split(","))), "--variant")
    if not name:
        raise ValueError(f"--variant {text!r} needs a name: NAME:overrides")
    return name, parsed["task"], parsed["ppo"], parsed["reward"]


def _matches(value: Any, hint: Any) -> tuple[bool, Any]:
    """(whether ``value`` fits the type ``hint``, the value converted: lists to tuples,
    ints to floats)."""
    origin = typing.get_origin(hint)
    if hint is Any:
        return True, value
    if origin in (typing.Union, types.UnionType):
        for option in typing.get_args(hint):
            ok, converted = _matches(value, option)
            if ok:
                return True, converted
        return False, value
    if hint is type(None):
        return value is None, value
    if hint is bool:
        return isinstance(value, bool), value
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool), value
    if hint is float:
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        return ok, float(value) if ok else value
    if hint is str:
        return isinstance(value, str), value
    if origin is tuple:
        if not isinstance(value, list | tuple):
            return False, value
        args = typing.get_args(hint)
        item_hint = args[0] if args else Any
        if (len(args) == 2 and args[1] is Ellipsis) or len(args) <= 1:
            items = [_matches(v, item_hint) for v in value]
        elif len(args) == len(value):
            items = [_matches(v, a) for v, a in zip(value, args, strict=True)]
        else:
            return False, value
        return all(ok for ok, _ in items), tuple(v for _, v in items)
    return isinstance(value, hint) if isinstance(hint, type) else True, value


def check_field(cls: type, scope: str, field: str, value: Any) -> Any:
    """``value`` checked against field ``field`` of dataclass ``cls`` (converted: lists to
    tuples, ints to floats); an unknown field or a wrong type raises ValueError naming both."""
    fields = {f.name for f in dataclasses.fields(cls)}
    if field not in fields:
        raise ValueError(f"{scope}.{field}: {cls.__name__} has no field {field!r}; valid: "
                         f"{', '.join(sorted(fields))}")
    hint = typing.get_type_hints(cls)[field]
    ok, converted = _matches(value, hint)
    if not ok:
        name = getattr(hint, "__name__", None) or str(hint).replace("typing.", "")
        raise ValueError(f"{scope}.{field}={value!r}: expected {name}")
    return converted
