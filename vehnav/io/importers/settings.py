"""Import settings: small TOML files validated against a per-format schema.

A schema is ``{table: {key: Setting}}``; `load_settings` fills defaults, refuses unknown
tables and keys (with a "did you mean"), wrong types and values that fail the key's check,
each as a `ConfigError` naming the file, the line and the key (`vehnav.toml_errors`).
`settings_toml` writes the settings used, each key with its help as a comment: the
``import.toml`` of an imported drive, which the user edits and passes back with
``--settings``.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import tomli_w

from vehnav.toml_errors import ConfigError, TomlContext

_KINDS = {"str": (str,), "bool": (bool,), "float": (int, float), "int": (int,), "list": (list,),
          "str|int": (str, int)}


@dataclass(frozen=True)
class Setting:
    """One settings key: its kind (str, bool, float, int, list, str|int), its default
    (None: optional, no value), a check returning the problem or None, and a help line."""

    kind: str
    default: Any = None
    help: str = ""
    check: Callable[[Any], str | None] | None = None
    required: bool = False


Schema = dict[str, dict[str, Setting]]


def _type_ok(kind: str, v: Any) -> bool:
    if isinstance(v, bool) and kind not in ("bool",):
        return False
    if not isinstance(v, _KINDS[kind]):
        return False
    return not (kind == "float" and not math.isfinite(float(v)))


def load_settings(schema: Schema, path: str | Path | None = None, text: str | None = None,
                  base: dict[str, dict[str, Any]] | None = None) -> dict[str, dict[str, Any]]:
    """Settings from a TOML file (or ``text``) over ``base`` (default: the schema's defaults)."""
    out = {t: {k: s.default for k, s in keys.items()} for t, keys in schema.items()}
    for t, kv in (base or {}).items():
        out[t].update(kv)
    if path is None and text is None:
        raw, where = {}, "<defaults>"
    else:
        where = str(path) if path is not None else "<settings>"
        if text is None:
            try:
                text = Path(path).read_text(encoding="utf-8")
            except FileNotFoundError:
                raise ConfigError(f"{path}: settings file not found") from None
        try:
            raw = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{where}: not valid TOML: {exc}") from None
    ctx = TomlContext(where, text or "")
    for t, kv in raw.items():
        if t not in schema:
            close = difflib.get_close_matches(t, list(schema), n=1)
            hint = f" (did you mean [{close[0]}]?)" if close else f" (expected one of: {', '.join(schema)})"
            raise ConfigError(f"{where}: unknown table [{t}]{hint}")
        if not isinstance(kv, dict):
            raise ctx.fail(t, None, "must be a table")
        for k, v in kv.items():
            if k not in schema[t]:
                close = difflib.get_close_matches(k, list(schema[t]), n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else f" (expected one of: {', '.join(schema[t])})"
                raise ctx.fail(t, k, f"unknown key '{k}'{hint}")
            s = schema[t][k]
            if not _type_ok(s.kind, v):
                raise ctx.fail(t, k, f"key '{k}' must be {s.kind.replace('|', ' or ')}, got {type(v).__name__} {v!r}")
            problem = s.check(v) if s.check else None
            if problem:
                raise ctx.fail(t, k, f"key '{k}': {problem}")
            out[t][k] = float(v) if s.kind == "float" else v
    for t, keys in schema.items():
        for k, s in keys.items():
            if s.required and out[t][k] is None:
                raise ConfigError(f"{where}: [{t}] missing key '{k}' ({s.help})")
    return out


def inline_value(v: Any) -> str:
    """A TOML value on one line (arrays inline, nested arrays too)."""
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(inline_value(x) for x in v) + "]"
    return tomli_w.dumps({"x": v}).strip()[len("x = "):]


def settings_toml(schema: Schema, values: dict[str, dict[str, Any]], title: str) -> str:
    """The settings as TOML, each key followed by its help as a comment; unset optional
    keys are written as comments."""
    lines = [f"# {line}" for line in title.splitlines()] + [""]
    for t, keys in schema.items():
        lines.append(f"[{t}]")
        for k, s in keys.items():
            v = values[t][k]
            if v is None:
                lines.append(f"# {k} = ...".ljust(40) + f"  # (not set) {s.help}")
            else:
                lines.append(f"{k} = {inline_value(v)}".ljust(40) + f"  # {s.help}")
        lines.append("")
    return "\n".join(lines)
