"""Groups of similar agents in a scenario file: a count and a layout instead of a table each.

A ``[[ugv]]``, ``[[uav]]`` or ``[[beacon]]`` table with ``count = N`` is a
template for N members. `expand_groups` turns it into N ordinary tables before
the scenario is validated, so every member is then read, checked and resolved
(``scenario.resolved.toml``) like a table written out by hand:

- ``id`` is the members' prefix: ids ``PREFIX1`` .. ``PREFIXN``, numbering
  going on over the earlier groups of the same prefix in the same array.
- ``layout`` (optional) places member k (0-based) relative to the template:

  ``{ type = "grid", spacing_m = [DN, DE], columns = C }``
      adds ``[(k mod C) * DN, (k div C) * DE, 0]`` (m, n frame) to the
      template's ``position_n_m`` (UGV, beacon) or ``path.centre_n_m`` (UAV).
  ``{ type = "around", role = "ugv" }``
      (UAVs) member k orbits rover k: ``path.centre_n_m`` takes the north
      and east of the k-th ``[[ugv]]`` (after its own groups are expanded)
      and keeps the template's down.
- ``step`` (optional) ``{ "DOTTED.KEY" = X, ... }`` adds ``k * X`` to a number
  the template sets, e.g. ``step = { "path.azimuth0_deg" = 45.0 }``.

In ``[radio.schedule]``, an entry of ``groups`` or ``fixed_anchors`` may be a
shell pattern (``"uav*"``, ``"beacon?"``): it stands for every agent id it
matches, in file order.
"""

from __future__ import annotations

import copy
import fnmatch
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from swarm_relnav.config import Where, param, read_config
from swarm_relnav.errors import ConfigError

__all__ = ["expand_groups"]

_ROLES = ("ugv", "beacon", "uav")      # "around" layouts read the expanded rovers
_GROUP_KEYS = ("count", "layout", "step")
_PATTERN = re.compile(r"[*?\[]")


def _number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _place_key(role: str) -> tuple[str, ...]:
    return ("path", "centre_n_m") if role == "uav" else ("position_n_m",)


def _get(table: Mapping, dotted: Sequence[str]) -> Any:
    for part in dotted:
        if not isinstance(table, Mapping) or part not in table:
            return None
        table = table[part]
    return table


def _set(table: dict, dotted: Sequence[str], value: Any) -> None:
    for part in dotted[:-1]:
        table = table[part]
    table[dotted[-1]] = value


@dataclass(frozen=True)
class GridLayout:
    """``{ type = "grid", spacing_m = [DN, DE], columns = C }``."""

    type: str = param(choices=("grid",))
    spacing_m: tuple[float, float] = param()
    columns: int = param(min_value=1)


@dataclass(frozen=True)
class AroundLayout:
    """``{ type = "around", role = "ugv" }``."""

    type: str = param(choices=("around",))
    role: str = param(choices=("ugv",))


_LAYOUTS = {"grid": GridLayout, "around": AroundLayout}


def _offsets(role: str, table: Mapping, count: int, where: Where,
             rovers: list[Mapping]) -> list[tuple[float, float, float] | None]:
    """Per member: (n, e, d) added to the place (grid), or the place itself (around)."""
    kind = table.get("type")
    if kind not in _LAYOUTS:
        raise ConfigError(f"{where.key('type')}: expected \"grid\" or \"around\", got {kind!r}")
    layout = read_config(_LAYOUTS[kind], table, where)
    if isinstance(layout, GridLayout):
        (dn, de), cols = layout.spacing_m, layout.columns
        return [((k % cols) * dn, (k // cols) * de, 0.0) for k in range(count)]
    if role != "uav":
        raise ConfigError(f"{where.key('type')}: \"around\" places UAVs around rovers: "
                          f"it goes in a [[uav]] group")
    if count > len(rovers):
        raise ConfigError(f"{where.key('type')}: {count} UAVs around {len(rovers)} "
                          "rovers ([[ugv]]): one rover per UAV of the group")
    out = []
    for k in range(count):
        p = rovers[k].get("position_n_m")
        if not isinstance(p, list) or len(p) != 3 or not all(_number(x) for x in p):
            raise ConfigError(f"{where.key('role')}: rover {rovers[k].get('id')!r} has no "
                              "position_n_m to orbit")
        out.append((float(p[0]), float(p[1]), None))
    return out


def _members(role: str, template: Mapping, where: Where, numbers: dict[str, int],
             rovers: list[Mapping]) -> list[dict]:
    count = template["count"]
    if not isinstance(count, int) or isinstance(count, bool) or count < 1:
        raise ConfigError(f"{where.key('count')}: expected an integer >= 1, got {count!r}")
    prefix = template.get("id")
    if not isinstance(prefix, str):
        raise ConfigError(f"{where.key('id')}: a group needs its id prefix, e.g. id = \"{role}\"")
    base = copy.deepcopy({k: v for k, v in template.items() if k not in _GROUP_KEYS})
    layout = template.get("layout")
    place = _place_key(role)
    offsets: list = [None] * count
    if layout is not None:
        if not isinstance(layout, Mapping):
            raise ConfigError(f"{where.key('layout')}: expected a table, got {layout!r}")
        if role == "uav" and not isinstance(base.get("path"), Mapping):
            raise ConfigError(f"{where.key('path')}: missing")
        p0 = _get(base, place)
        if role == "uav" and p0 is None:
            p0 = [0.0, 0.0, 0.0]       # `OrbitPath`'s default centre
            _set(base, place, p0)
        if not (isinstance(p0, list) and len(p0) == 3 and all(_number(x) for x in p0)):
            raise ConfigError(f"{where.key('.'.join(place))}: a layout needs the "
                              "first member's place [n, e, d] in m")
        offsets = _offsets(role, layout, count, where.sub("layout"), rovers)
    step = template.get("step", {})
    if not isinstance(step, Mapping):
        raise ConfigError(f"{where.key('step')}: expected a table, got {step!r}")
    for dotted, inc in step.items():
        if not _number(inc):
            raise ConfigError(f"{where.sub('step').key(dotted)}: expected a number, got {inc!r}")
        parts = dotted.split(".")
        for n in range(1, len(parts)):
            parent = _get(base, parts[:n])
            if parent is not None and not isinstance(parent, Mapping):
                raise ConfigError(f"{where.key('.'.join(parts[:n]))}: expected a table, got "
                                  f"{parent!r}")
        value = _get(base, parts)
        if value is None:
            raise ConfigError(f"{where.sub('step').key(dotted)}: unknown key (the group's "
                              f"table sets no {dotted} to step)")
        if not _number(value):
            raise ConfigError(f"{where.key(dotted)}: expected a number (step.{dotted} steps "
                              f"it), got {value!r}")
    first = numbers.get(prefix, 0)
    numbers[prefix] = first + count
    out = []
    for k in range(count):
        m = copy.deepcopy(base)
        m["id"] = f"{prefix}{first + k + 1}"
        off = offsets[k]
        if off is not None:
            p = list(_get(m, place))
            if off[2] is None:        # "around": north and east of the rover
                p[0], p[1] = off[0], off[1]
            else:
                p = [p[i] + off[i] for i in range(3)]
            _set(m, place, p)
        for dotted, inc in step.items():
            parts = dotted.split(".")
            _set(m, parts, _get(m, parts) + k * inc)
        out.append(m)
    return out


def _expand_patterns(entries: Any, ids: list[str], where: Where) -> Any:
    if not isinstance(entries, list):
        return entries
    out = []
    for e in entries:
        if isinstance(e, str) and _PATTERN.search(e):
            hits = fnmatch.filter(ids, e)
            if not hits:
                raise ConfigError(f"{where}: {e!r} matches no agent id")
            out.extend(hits)
        else:
            out.append(e)
    return out


def expand_groups(data: Mapping[str, Any], fname: str
                  ) -> tuple[dict[str, Any], dict[str, list[Where]]]:
    """``data`` (a scenario's TOML table) with every group written out as member tables.

    A table without ``count`` stays as it is; so does a file without groups or id
    patterns (the same dict content comes back). Also returns, per role, the file's
    table of each member (``uav[1]`` for every member of the second ``[[uav]]``), which
    errors about a member name.
    """
    top = Where(fname)
    out = dict(data)
    origins: dict[str, list[Where]] = {}
    rovers: list[Mapping] = []
    ids: list[str] = []
    for role in _ROLES:
        arr = data.get(role)
        if not isinstance(arr, list):
            origins[role] = [top.sub(role).item(i) for i in range(len(arr or ()))]
            continue
        numbers: dict[str, int] = {}
        expanded: list = []
        origins[role] = []
        for i, t in enumerate(arr):
            where = top.sub(role).item(i)
            if isinstance(t, Mapping) and "count" in t:
                group = _members(role, t, where, numbers, rovers)
            else:
                group = [t]
            expanded.extend(group)
            origins[role].extend([where] * len(group))
        out[role] = expanded
        ids.extend(t["id"] for t in expanded if isinstance(t, Mapping)
                   and isinstance(t.get("id"), str))
        if role == "ugv":
            rovers = [t for t in expanded if isinstance(t, Mapping)]
    radio = data.get("radio")
    sched = radio.get("schedule") if isinstance(radio, Mapping) else None
    if isinstance(sched, Mapping):
        sw = top.sub("radio").sub("schedule")
        s = dict(sched)
        if isinstance(s.get("groups"), list):
            s["groups"] = [_expand_patterns(g, ids, sw.sub("groups").item(j))
                           for j, g in enumerate(s["groups"])]
        if "fixed_anchors" in s:
            s["fixed_anchors"] = _expand_patterns(s["fixed_anchors"], ids,
                                                  sw.sub("fixed_anchors"))
        out["radio"] = {**radio, "schedule": s}
    return out, origins
