"""Configuration tables declared once: each key's type, range, default and help together.

A robot package declares each table of its scenario files as a frozen dataclass whose
fields are made by [`setting`][hybridkit.configuration.setting]. From that one
declaration:

- [`read_table`][hybridkit.configuration.read_table] checks a table read from TOML and
  builds the dataclass, refusing an unknown key, a missing one, a value of the wrong
  type, out of range or of the wrong length with a
  [`ConfigurationError`][hybridkit.errors.ConfigurationError] that names the key
  (``"controller.K: must be > 0, got -1.0"``);
- [`settings_table`][hybridkit.configuration.settings_table] writes the Markdown table
  of its keys for the docs, so the docs cannot drift from the checks.

Checks that involve several keys (a sampling period no longer than the duration) stay
with the robot package, after [`read_table`][hybridkit.configuration.read_table].
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Literal, TypeVar

from hybridkit.errors import ConfigurationError

Kind = Literal["number", "integer", "boolean", "choice", "text", "vector", "ids", "names"]

Table = TypeVar("Table")

_SETTING = "hybridkit.setting"


@dataclass(frozen=True)
class Setting:
    """What one key accepts (see [`setting`][hybridkit.configuration.setting])."""

    help: str
    kind: Kind = "number"
    above: float | None = None
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[Any, ...] = ()
    length: int | str | None = None
    unit: str = ""
    default_text: str = ""
    default_from: Callable[[Mapping[str, Any]], Any] | None = None

    def describe(self) -> str:
        """What the key accepts, in words, for the docs."""
        if self.kind == "choice":
            return " or ".join(f'`"{c}"`' if isinstance(c, str) else f"`{c}`" for c in self.choices)
        if self.kind == "boolean":
            return "`true` or `false`"
        if self.kind == "text":
            return "text"
        if self.kind in ("vector", "ids", "names"):
            what = {"vector": "numbers", "ids": "distinct integers", "names": "distinct names"}[
                self.kind
            ]
            if self.length is None:
                return f"a list of {what}" + self._range()
            count = f"`{self.length}`" if isinstance(self.length, str) else str(self.length)
            return f"{count} {what}" + self._range()
        return ("an integer" if self.kind == "integer" else "a number") + self._range()

    def _range(self) -> str:
        parts = []
        if self.above is not None:
            parts.append(f"> {self.above:g}")
        if self.minimum is not None:
            parts.append(f">= {self.minimum:g}")
        if self.maximum is not None:
            parts.append(f"<= {self.maximum:g}")
        return (", " + " and ".join(parts)) if parts else ""


def setting(
    default: Any = dataclasses.MISSING,
    *,
    help: str,
    kind: Kind = "number",
    above: float | None = None,
    minimum: float | None = None,
    maximum: float | None = None,
    choices: tuple[Any, ...] = (),
    length: int | str | None = None,
    unit: str = "",
    default_text: str = "",
    default_from: Callable[[Mapping[str, Any]], Any] | None = None,
) -> Any:
    """A dataclass field that is one key of a configuration table.

    Args:
        default: The value when the key is absent; none makes the key required.
        help: What the key means, for the docs (one phrase).
        kind: ``"number"`` (a finite float), ``"integer"``, ``"boolean"``, ``"choice"``
            (one of ``choices``), ``"text"`` (non-empty), ``"vector"`` (``length`` finite
            numbers, a tuple), ``"ids"`` (``length`` distinct integers in
            ``[minimum, maximum]``, a tuple) or ``"names"`` (``length`` distinct
            non-empty strings, a tuple: a robot's joint names).
        above: The value must be greater than this.
        minimum: The value (an id's, for ``"ids"``) must be at least this.
        maximum: The value (an id's, for ``"ids"``) must be at most this.
        length: A vector's length, or the name of a value in
            [`read_table`][hybridkit.configuration.read_table]'s ``context`` (``"links -
            1"``), shown so in the docs.
        unit: Shown in the docs (``"m"``, ``"s"``, ``"rad"``).
        default_text: The default as the docs show it, when the value would not say it
            (a default that depends on the context).
        default_from: The default computed from the context, when the key is absent.
    """
    rule = Setting(
        help, kind, above, minimum, maximum, tuple(choices), length, unit, default_text,
        default_from,
    )  # fmt: skip
    if default_from is not None:
        return dataclasses.field(default=None, metadata={_SETTING: rule})
    if isinstance(default, list):
        default = tuple(default)
    return dataclasses.field(default=default, metadata={_SETTING: rule})


def settings_of(table: type[Any]) -> list[tuple[str, Setting, Any]]:
    """The keys of a table dataclass: ``(name, rule, default)``, in declaration order
    (``dataclasses.MISSING`` for a required key)."""
    found = []
    for field in dataclasses.fields(table):
        rule = field.metadata.get(_SETTING)
        if isinstance(rule, Setting):
            found.append((field.name, rule, field.default))
    return found


def read_table(
    table: type[Table],
    raw: object,
    name: str,
    context: Mapping[str, Any] | None = None,
    **given: Any,
) -> Table:
    """``table`` built from ``raw`` (a TOML table) after checking every key.

    ``name`` is the table's name in messages (``"controller"``); ``context`` holds the
    values lengths and defaults refer to (``{"links - 1": 5}``); ``given`` sets fields that
    are not keys of the file.

    Raises:
        ConfigurationError: naming ``name.key`` and what was expected.
    """
    if not isinstance(raw, Mapping):
        raise ConfigurationError(name, "must be a table")
    context = dict(context or {})
    rules = settings_of(table)
    allowed = [key for key, _, _ in rules]
    unknown = sorted(set(raw) - set(allowed))
    if unknown:
        raise ConfigurationError(
            f"{name}.{unknown[0]}", f"unknown key; expected one of {sorted(allowed)}"
        )
    values = dict(given)
    for key, rule, default in rules:
        if key in raw:
            values[key] = check_setting(f"{name}.{key}", raw[key], rule, context)
        elif rule.default_from is not None:
            values[key] = rule.default_from(context)
        elif default is dataclasses.MISSING:
            raise ConfigurationError(f"{name}.{key}", "is missing")
    return table(**values)


def check_setting(where: str, value: Any, rule: Setting, context: Mapping[str, Any]) -> Any:
    """``value`` as ``rule`` accepts it (a float, an int, a tuple ...), or the error."""
    if rule.kind == "boolean":
        if not isinstance(value, bool):
            raise ConfigurationError(where, f"must be true or false, got {value!r}")
        return value
    if rule.kind == "choice":
        if value not in rule.choices or isinstance(value, bool) != any(
            isinstance(c, bool) for c in rule.choices
        ):
            raise ConfigurationError(where, f"must be one of {list(rule.choices)}, got {value!r}")
        return value
    if rule.kind == "text":
        if not isinstance(value, str) or not value:
            raise ConfigurationError(where, f"must be a non-empty string, got {value!r}")
        return value
    if rule.kind in ("vector", "ids", "names"):
        return _sequence(where, value, rule, context)
    if rule.kind == "integer":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigurationError(where, f"must be an integer, got {value!r}")
    elif isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigurationError(where, f"must be a finite number, got {value!r}")
    _in_range(where, value, rule)
    return value if rule.kind == "integer" else float(value)


def _in_range(where: str, value: float, rule: Setting) -> None:
    shown = value if isinstance(value, int) and rule.kind == "integer" else repr(value)
    if rule.above is not None and not value > rule.above:
        raise ConfigurationError(where, f"must be > {rule.above:g}, got {shown}")
    if rule.minimum is not None and value < rule.minimum:
        raise ConfigurationError(where, f"must be >= {rule.minimum:g}, got {shown}")
    if rule.maximum is not None and value > rule.maximum:
        raise ConfigurationError(where, f"must be <= {rule.maximum:g}, got {shown}")


def _sequence(where: str, value: Any, rule: Setting, context: Mapping[str, Any]) -> tuple[Any, ...]:
    length = context[rule.length] if isinstance(rule.length, str) else rule.length
    what = {"vector": "numbers", "ids": "ids", "names": "names"}[rule.kind]
    if not isinstance(value, list) or (length is not None and len(value) != length):
        got = f"{len(value)} values" if isinstance(value, list) else repr(value)
        raise ConfigurationError(where, f"must be a list of {length} {what}, got {got}")
    if rule.kind == "names":
        for item in value:
            if not isinstance(item, str) or not item:
                raise ConfigurationError(where, f"must hold non-empty strings, got {item!r}")
        if len(set(value)) != len(value):
            raise ConfigurationError(where, f"repeats a name: {value}")
        return tuple(value)
    if rule.kind == "ids":
        low, high = rule.minimum, rule.maximum
        if any(
            isinstance(v, bool)
            or not isinstance(v, int)
            or (low is not None and v < low)
            or (high is not None and v > high)
            for v in value
        ):
            span = f" in {low:g}..{high:g}" if low is not None and high is not None else ""
            raise ConfigurationError(where, f"must hold integer ids{span}, got {value}")
        if len(set(value)) != len(value):
            raise ConfigurationError(where, f"repeats an id: {value}")
        return tuple(value)
    for item in value:
        if isinstance(item, bool) or not isinstance(item, (int, float)) or not math.isfinite(item):
            raise ConfigurationError(where, f"must hold finite numbers, got {item!r}")
    return tuple(float(v) for v in value)


def settings_table(table: type[Any], name: str) -> str:
    """The Markdown table of ``table``'s keys: key, meaning, accepted values, default."""
    lines = [
        f"| `[{name}]` key | meaning | accepts | default |",
        "| --- | --- | --- | --- |",
    ]
    for key, rule, default in settings_of(table):
        unit = f" [{rule.unit}]" if rule.unit else ""
        lines.append(
            f"| `{key}` | {rule.help}{unit} | {rule.describe()} | {_default_text(rule, default)} |"
        )
    return "\n".join(lines) + "\n"


def _default_text(rule: Setting, default: Any) -> str:
    if rule.default_text:
        return rule.default_text
    if default is dataclasses.MISSING:
        return "required"
    if isinstance(default, bool):
        return f"`{str(default).lower()}`"
    if isinstance(default, str):
        return f'`"{default}"`'
    if default is None:
        return "none"
    if isinstance(default, tuple):
        return (
            "`[" + ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in default) + "]`"
        )
    return f"`{default:g}`" if isinstance(default, float) else f"`{default}`"
