"""One reader for every configuration table: a TOML mapping -> a validated frozen dataclass.

The rules (documented for users in docs/scenarios.md, "Keys and units"):

- A table's keys are the dataclass's field names; each carries its unit (``rate_hz``,
  ``sigma_m``, ``phi0_rad``). A key no field takes is a `ConfigError` naming the file and
  the dotted key (``paper_circle.toml: uav[0].aiding.laser.stale_s: unknown key``).
- Units are converted at the edge by key suffix (`UNIT_SUFFIXES`): a key that is not a
  field itself but ends in ``_deg`` names the field ending in ``_rad`` and is multiplied
  by pi/180 (``phi0_deg = 90.0`` is ``phi0_rad = pi/2``); likewise ``_deg_s`` -> ``_rad_s``,
  ``_mm`` -> ``_m`` and ``_ms`` -> ``_s``; a list of numbers is converted entry by entry.
  Giving the same field twice (``phi0_deg`` and ``phi0_rad``) is an error.
- A renamed key keeps working under its old name: a class lists them in
  ``CONFIG_ALIASES`` (old key -> new key, dotted for a key of a sub-table); reading the
  old name logs a one-line warning naming the file, the key and its new name.
- A key left out takes the field's default; a field without one is required, unless
  its type allows None (TOML has no null: a key left out is None there).
- Values are checked against the field's type (number, integer, bool, string, fixed or
  variable length lists, a nested config table, an array of tables) and against the
  bounds of `param` metadata before the dataclass is built; the dataclass's own
  ``__post_init__`` checks follow, their errors prefixed with the file and table.

`to_table` is the inverse: a dataclass back to a mapping in file units (angles in
degrees, written so that reading them back gives the very same floats), and `dumps`
writes such a mapping as TOML text.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import re
import types
import typing
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

from .errors import ConfigError, InputError
from .wire import valid_id

__all__ = ["Where", "UNIT_SUFFIXES", "param", "read_config", "to_table", "dumps", "toml_value"]

log = logging.getLogger(__name__)

T = TypeVar("T")
_DEG = math.pi / 180.0

#: (file suffix, SI suffix, factor to SI); the longest matching suffix applies.
UNIT_SUFFIXES: tuple[tuple[str, str, float], ...] = (
    ("_deg_s", "_rad_s", _DEG),
    ("_deg", "_rad", _DEG),
    ("_mm", "_m", 1e-3),
    ("_ms", "_s", 1e-3),
)
#: SI suffixes written back in degrees by `to_table` (file units: degrees at the edge).
_TO_DEGREES = (("_rad_s", "_deg_s"), ("_rad", "_deg"))


@dataclasses.dataclass(frozen=True)
class Where:
    """A place in a configuration file: the file and the dotted path of a table."""

    file: str
    path: str = ""

    def key(self, name: str) -> str:
        """``file: path.name`` for an error about one key."""
        dotted = f"{self.path}.{name}" if self.path else name
        return f"{self.file}: {dotted}"

    def sub(self, name: str) -> Where:
        return Where(self.file, f"{self.path}.{name}" if self.path else name)

    def item(self, i: int) -> Where:
        return Where(self.file, f"{self.path}[{i}]")

    def __str__(self) -> str:
        return f"{self.file}: {self.path}" if self.path else self.file

    @classmethod
    def of(cls, where: Where | str) -> Where:
        return where if isinstance(where, Where) else cls(where)


def param(default: Any = dataclasses.MISSING, *, default_factory: Any = dataclasses.MISSING,
          above: float | None = None, min_value: float | None = None,
          max_value: float | None = None, choices: tuple[str, ...] | None = None,
          agent_id: bool = False) -> Any:
    """A dataclass field with bounds that `read_config` checks and names in its errors.

    Its numbers must be finite (a field without `param` leaves that to the class).
    ``above``: every number (each entry of a list) > above; ``min_value`` / ``max_value``:
    >= / <=; ``choices``: the allowed strings; ``agent_id``: matches ``[A-Za-z0-9_-]{1,32}``.
    """
    rules = {k: v for k, v in (("above", above), ("min", min_value), ("max", max_value),
                               ("choices", choices), ("agent_id", agent_id or None))
             if v is not None}
    rules["finite"] = True
    return dataclasses.field(default=default, default_factory=default_factory, metadata=rules)


def _si_key(key: str) -> tuple[str, float] | None:
    for file_suffix, si_suffix, factor in UNIT_SUFFIXES:
        if key.endswith(file_suffix) and len(key) > len(file_suffix):
            return key[:-len(file_suffix)] + si_suffix, factor
    return None


def _scale(value: Any, factor: float) -> Any:
    if isinstance(value, bool):
        return value
    if isinstance(value, int | float):
        return value * factor
    if isinstance(value, list | tuple):
        return [_scale(v, factor) for v in value]
    return value


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _describe(tp: Any) -> str:
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    return getattr(tp, "__name__", str(tp))


def _coerce(value: Any, tp: Any, where: Where, key: str, default: Any) -> Any:
    """``value`` checked against the type ``tp`` (lists -> tuples, ints -> floats)."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _coerce(value, args[0], where, key, default)
    if tp is Any or tp is dict or origin in (dict, Mapping) or tp is Mapping:
        return value
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where.key(key)}: expected a table, got {value!r}")
        return read_config(tp, value, where.sub(key),
                           defaults=default if isinstance(default, tp) else None)
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where.key(key)}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            item_tp = args[0]
            if dataclasses.is_dataclass(item_tp):
                if not all(isinstance(v, Mapping) for v in value):
                    raise ConfigError(f"{where.key(key)}: expected an array of tables")
                base = where.sub(key)
                return tuple(read_config(item_tp, v, base.item(i)) for i, v in enumerate(value))
            return tuple(_coerce(v, item_tp, where, key, None) for v in value)
        if len(value) != len(args):
            raise ConfigError(f"{where.key(key)}: expected a list of {len(args)} "
                              f"{'numbers' if args[0] is float else 'items'}, got {value!r}")
        return tuple(_coerce(v, a, where, key, None) for v, a in zip(value, args, strict=True))
    if tp is float:
        if not _is_number(value) or math.isnan(value):
            raise ConfigError(f"{where.key(key)}: expected a number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where.key(key)}: expected an integer, got {value!r}")
        return value
    if tp in (bool, str):
        if not isinstance(value, tp):
            raise ConfigError(f"{where.key(key)}: expected {_describe(tp)}, got {value!r}")
        return value
    return value


#: The highest rate a ``*_hz`` key may have, Hz.
MAX_RATE_HZ = 10_000.0


def _check_rules(value: Any, rules: Mapping[str, Any], where: Where, key: str) -> None:
    numbers = [v for v in (value if isinstance(value, tuple) else (value,)) if _is_number(v)]
    for x in numbers:
        if "finite" in rules and not math.isfinite(x):
            raise ConfigError(f"{where.key(key)}: expected a finite number, got {value!r}")
        if "above" in rules and not x > rules["above"]:
            raise ConfigError(f"{where.key(key)}: expected a number > {rules['above']}, "
                              f"got {value!r}")
        if "min" in rules and not x >= rules["min"]:
            raise ConfigError(f"{where.key(key)}: expected a number >= {rules['min']}, "
                              f"got {value!r}")
        if "max" in rules and not x <= rules["max"]:
            raise ConfigError(f"{where.key(key)}: expected a number <= {rules['max']}, "
                              f"got {value!r}")
    if key.endswith("_hz") and any(x > MAX_RATE_HZ for x in numbers):
        raise ConfigError(f"{where.key(key)}: {value!r} Hz is above {MAX_RATE_HZ:g} Hz, "
                          "more than any rate of this system could be")
    if "choices" in rules and value not in rules["choices"]:
        raise ConfigError(f"{where.key(key)}: expected one of {', '.join(rules['choices'])}; "
                          f"got {value!r}")
    if "agent_id" in rules and not valid_id(value):
        raise ConfigError(f"{where.key(key)}: {value!r} is not a valid id "
                          f"([A-Za-z0-9_-]{{1,32}})")


def _apply_aliases(cls: type, table: dict, where: Where) -> dict:
    """Move every old key of ``cls.CONFIG_ALIASES`` to its new (possibly dotted) place."""
    for old, new in getattr(cls, "CONFIG_ALIASES", {}).items():
        if old not in table:
            continue
        log.warning("%s: deprecated key, now %s; read as that", where.key(old),
                    where.sub(new).path)
        value = table.pop(old)
        *tables, leaf = new.split(".")
        t = table
        for name in tables:
            sub = t.get(name, {})
            if not isinstance(sub, Mapping):
                raise ConfigError(f"{where.key(name)}: expected a table, got {sub!r}")
            t[name] = t = dict(sub)
        if leaf in t:
            raise ConfigError(f"{where.key(old)}: given twice, also as {new}")
        t[leaf] = value
    return table


def read_config(cls: type[T], table: Mapping[str, Any], where: Where | str, *,
                defaults: Any = None, given: Mapping[str, Any] | None = None) -> T:
    """Build the config dataclass ``cls`` from one TOML table (see the module docstring).

    Parameters
    ----------
    cls : a frozen config dataclass.
    table : key -> value as `tomllib` gives it; nested tables for nested config fields.
    where : the file and dotted table path quoted in errors (a `Where`, or a string that
        names file and table, e.g. ``"s.toml [radio.ranging]"``).
    defaults : an instance of ``cls`` (or a field -> value mapping) whose values stand for
        keys the table leaves out; otherwise the fields' own defaults.
    given : field -> value set by the caller, not from the table (not keys of the file).

    Raises
    ------
    ConfigError
        On an unknown, missing, repeated or mistyped key, a value out of bounds, or an
        invalid combination (the dataclass's own checks); the message names file and key.
    """
    where = Where.of(where)
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: expected a table, got {table!r}")
    given = dict(given or {})
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name not in given}
    hints = typing.get_type_hints(cls)
    if dataclasses.is_dataclass(defaults):
        defaults = {f.name: getattr(defaults, f.name) for f in dataclasses.fields(defaults)}
    defaults = dict(defaults or {})
    table = _apply_aliases(cls, dict(table), where)
    values: dict[str, Any] = {}
    source_key: dict[str, str] = {}
    for key, value in table.items():
        name = key
        if key not in fields:
            si = _si_key(key)
            if si is None or si[0] not in fields:
                raise ConfigError(f"{where.key(key)}: unknown key (known: "
                                  f"{', '.join(sorted(fields))})")
            name, value = si[0], _scale(value, si[1]) if _is_numbers(value) else value
        if name in source_key:
            raise ConfigError(f"{where.key(key)}: given twice, also as {source_key[name]}")
        source_key[name] = key
        f = fields[name]
        default = defaults.get(name, _field_default(f))
        values[name] = _coerce(value, hints[name], where, key, default)
        _check_rules(values[name], f.metadata, where, key)
    for name, f in fields.items():
        if name in values:
            continue
        if name in defaults:
            values[name] = defaults[name]
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            if not _optional(hints[name]):
                raise ConfigError(f"{where.key(name)}: missing")
            values[name] = None
    return _build(cls, {**values, **given}, where)


def _optional(tp: Any) -> bool:
    return (typing.get_origin(tp) in (typing.Union, types.UnionType)
            and type(None) in typing.get_args(tp))


def _is_numbers(value: Any) -> bool:
    return _is_number(value) or (isinstance(value, list)
                                 and all(_is_number(v) or isinstance(v, list) for v in value))


def _field_default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


def _build(cls: Callable[..., T], kwargs: dict[str, Any], where: Where) -> T:
    try:
        return cls(**kwargs)
    except (ConfigError, InputError, ValueError, TypeError) as exc:
        msg = str(exc)
        prefix = f"{cls.__name__}."
        if msg.startswith(prefix):
            name, _, rest = msg[len(prefix):].partition(":")
            if name in kwargs and rest:
                raise ConfigError(f"{where.key(name)}:{rest}") from None
        raise ConfigError(f"{where}: {msg}") from None


# ------------------------------------------------------------------ writing


def _in_degrees(key: str, value: Any) -> tuple[str, Any] | None:
    """``(key_deg, value_deg)`` if the value in degrees reads back to the same radians."""
    suffixes = [(si, deg) for si, deg in _TO_DEGREES if key.endswith(si)]
    if not suffixes:
        return None
    si_suffix, deg_suffix = suffixes[0]
    xs = value if isinstance(value, list) else [value]
    if not all(isinstance(x, float) and math.isfinite(x) for x in xs):
        return None
    out = []
    for x in xs:
        for digits in range(1, 18):
            d = float(f"{x / _DEG:.{digits}g}")
            if d * _DEG == x:
                out.append(d)
                break
        else:
            return None
    return key[:-len(si_suffix)] + deg_suffix, out if isinstance(value, list) else out[0]


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value):
        return to_table(value)
    if isinstance(value, Mapping):
        return to_table(value)
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def to_table(obj: Any) -> dict[str, Any]:
    """A config dataclass (or mapping) as a TOML table in file units.

    Every field is written (None values are left out: TOML has no null, and a key left
    out reads back as None where None is its default). Angles (``_rad``, ``_rad_s``) are
    written in degrees (``_deg``, ``_deg_s``) where the degrees read back to the identical
    float, in radians otherwise; `read_config` of the result rebuilds an equal object.
    """
    items = ((f.name, getattr(obj, f.name)) for f in dataclasses.fields(obj)) \
        if dataclasses.is_dataclass(obj) else obj.items()
    out: dict[str, Any] = {}
    for key, value in items:
        if value is None:
            continue
        value = _plain(value)
        deg = _in_degrees(key, value)
        if deg is not None:
            key, value = deg
        out[key] = value
    return out


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _key(k: str) -> str:
    return k if _BARE_KEY.fullmatch(k) else json.dumps(k)


def toml_value(x: Any) -> str:
    """The TOML literal of a str, bool, int, float, list or inline table."""
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int | float):
        return repr(x)
    if isinstance(x, str):
        return json.dumps(x, ensure_ascii=False)
    if isinstance(x, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in x) + "]"
    if isinstance(x, Mapping):
        return "{ " + ", ".join(f"{_key(k)} = {toml_value(v)}" for k, v in x.items()) + " }"
    raise TypeError(f"no TOML form for {type(x).__name__}")


def _is_table_array(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, Mapping) for x in v)


def _emit(table: Mapping[str, Any], path: list[str], header: str | None,
          lines: list[str]) -> None:
    if header is not None:
        lines += ["", header]
    for k, v in table.items():
        if not isinstance(v, Mapping) and not _is_table_array(v):
            lines.append(f"{_key(k)} = {toml_value(v)}")
    for k, v in table.items():
        sub = path + [_key(k)]
        if isinstance(v, Mapping):
            _emit(v, sub, f"[{'.'.join(sub)}]", lines)
        elif _is_table_array(v):
            for item in v:
                _emit(item, sub, f"[[{'.'.join(sub)}]]", lines)


def dumps(table: Mapping[str, Any], comment: str = "") -> str:
    """TOML text of a table of str, bool, int, float, lists and tables.

    Floats are written with ``repr``, so `tomllib` reads back the identical values.
    ``comment`` lines go first, each prefixed with ``#``.
    """
    lines = [f"# {c}" if c else "#" for c in comment.splitlines()]
    _emit(table, [], None, lines)
    return "\n".join(lines).lstrip("\n") + "\n"
