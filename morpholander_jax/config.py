"""One configuration mechanism for the whole project: frozen dataclasses with dotted overrides.

Configs are nested frozen dataclasses (hashable, so jitted functions can close over them).
`override(cfg, ["ppo.num_envs=64", ...])` returns a new config; unknown keys and values that do
not parse as the field's type raise `ConfigError` naming the key. Each dataclass may define
`validate(self)` raising `ConfigError`; `validate(cfg)` walks the tree and calls them all.
"""
from __future__ import annotations

import ast
import dataclasses
import json
import typing
from typing import Any


class ConfigError(ValueError):
    """A bad configuration value; the message names the key."""


def _fields(cfg) -> dict[str, dataclasses.Field]:
    return {f.name: f for f in dataclasses.fields(cfg)}


def _resolve_type(cls, name: str):
    return typing.get_type_hints(cls)[name]


def _parse(text: str, typ, key: str):
    """Parse a command-line string into `typ` (bool, int, float, str, tuples of those)."""
    origin = typing.get_origin(typ)
    try:
        if typ is bool:
            low = text.strip().lower()
            if low in ("1", "true", "yes", "on"):
                return True
            if low in ("0", "false", "no", "off"):
                return False
            raise ValueError(text)
        if typ is int:
            value = ast.literal_eval(text)
            if isinstance(value, bool) or not isinstance(value, int):
                raise ValueError(text)
            return value
        if typ is float:
            return float(ast.literal_eval(text))
        if typ is str:
            return text
        if origin is tuple:
            args = typing.get_args(typ)
            value = ast.literal_eval(text)
            if not isinstance(value, (tuple, list)):
                value = (value,)
            if len(args) == 2 and args[1] is Ellipsis:
                return tuple(_parse(repr(v) if not isinstance(v, str) else v, args[0], key) for v in value)
            if len(args) != len(value):
                raise ValueError(text)
            return tuple(_parse(repr(v) if not isinstance(v, str) else v, a, key) for v, a in zip(value, args))
    except (ValueError, SyntaxError) as exc:
        raise ConfigError(f"{key}: cannot read {text!r} as {getattr(typ, '__name__', typ)}") from exc
    raise ConfigError(f"{key}: type {typ} cannot be set from the command line")


def set_path(cfg, key: str, text: str, _prefix: str = ""):
    """Return a copy of `cfg` with the dotted `key` set from the string `text`."""
    head, _, rest = key.partition(".")
    full = _prefix + head
    fields = _fields(cfg)
    if head not in fields:
        known = ", ".join(sorted(fields))
        raise ConfigError(f"unknown config key '{_prefix + key}' (known under '{_prefix or '.'}': {known})")
    current = getattr(cfg, head)
    if rest:
        if not dataclasses.is_dataclass(current):
            raise ConfigError(f"unknown config key '{_prefix + key}': '{full}' has no sub-keys")
        return dataclasses.replace(cfg, **{head: set_path(current, rest, text, full + ".")})
    if dataclasses.is_dataclass(current):
        raise ConfigError(f"config key '{full}' is a section; set one of its fields")
    return dataclasses.replace(cfg, **{head: _parse(text, _resolve_type(type(cfg), head), full)})


def get_path(cfg, key: str):
    """The value at dotted `key` (ConfigError if there is none)."""
    value = cfg
    for part in key.split("."):
        if not dataclasses.is_dataclass(value) or part not in _fields(value):
            raise ConfigError(f"unknown config key '{key}'")
        value = getattr(value, part)
    return value


def override(cfg, assignments: typing.Iterable[str]):
    """Apply `key=value` strings in order; raise ConfigError on the first bad one."""
    for item in assignments:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"override '{item}' is not of the form key=value")
        cfg = set_path(cfg, key.strip(), text.strip())
    return cfg


def validate(cfg) -> None:
    """Call `validate()` on every dataclass in the tree, children first."""
    for f in dataclasses.fields(cfg):
        child = getattr(cfg, f.name)
        if dataclasses.is_dataclass(child):
            try:
                validate(child)
            except ConfigError as exc:
                raise ConfigError(f"{f.name}.{exc}") from None
    check = getattr(cfg, "validate", None)
    if callable(check):
        check()


def from_dict(cls, data: dict):
    """Rebuild a config dataclass from `to_dict` output (e.g. a run's config.json); unknown keys
    raise ConfigError."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    hints = typing.get_type_hints(cls)
    unknown = set(data) - set(fields)
    if unknown:
        raise ConfigError(f"unknown config keys {sorted(unknown)} for {cls.__name__}")
    kwargs = {}
    for name, value in data.items():
        typ = hints[name]
        if dataclasses.is_dataclass(typ):
            kwargs[name] = from_dict(typ, value)
        elif typing.get_origin(typ) is tuple:
            kwargs[name] = tuple(value)
        else:
            kwargs[name] = value
    return cls(**kwargs)


def to_dict(cfg) -> dict[str, Any]:
    return dataclasses.asdict(cfg)


def to_json(cfg) -> str:
    return json.dumps(to_dict(cfg), indent=2, sort_keys=True)


def require(condition: bool, key: str, message: str) -> None:
    """Raise ConfigError('key: message') unless `condition`."""
    if not condition:
        raise ConfigError(f"{key}: {message}")
