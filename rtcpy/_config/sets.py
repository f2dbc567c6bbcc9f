"""Configuration: typed parameters and OpenRTM's named configuration sets.

A component declares its parameters as a pydantic model (`class Config(ConfigModel)`), with the names,
types and defaults of its specification. Named sets (`default`, `mode0`, ...) come from an OpenRTM `.conf`
file (`conf.<set>.<name>: value`, `conf.__widget__.*`, `conf.__constraints__.*`,
`configuration.active_config`) or from a YAML file of the same shape::

    configuration: {active_config: mode1}
    default: {start_deg: -90}
    mode1: {start_deg: 0}
    __constraints__: {start_deg: "-180<=x<=360"}

A set's value falls back to the `default` set, which falls back to the model's default. Strings are
converted to the declared type as OpenRTM does (`1,2,3` → list, `YES`/`true` → bool); unlike OpenRTM, a
failed conversion or a `__constraints__` violation is an error, never a silent fallback.

System overrides (`config:` in the system file, `--set`) are a layer above every set, so switching sets
keeps them. `ConfigurationSets.resolve` validates; nothing changes until a resolved value is applied.
"""

from __future__ import annotations

import re
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import ValidationError, create_model

from .params import ConfigModel, describe_parameters
from .properties import read_properties
from .yaml import load_yaml

__all__ = ["ConfigurationError", "ConfigurationSets", "Constraint"]


class ConfigurationError(ValueError):
    """A configuration value, set or file was refused; the values in force did not change. `names` are the
    parameters refused, when known."""

    def __init__(self, message: str, names: tuple[str, ...] = ()) -> None:
        super().__init__(message)
        self.names = names


_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_RANGE = re.compile(rf"^\s*(?:({_NUM})\s*(<=|<)\s*)?x\s*(?:(<=|<|>=|>)\s*({_NUM}))?\s*$")


@dataclass(frozen=True)
class Constraint:
    """An OpenRTM `__constraints__` entry: a range (`0<=x<=150`, `x<5`, `x>=0`) or an enumeration
    (`(a,b,c)`). Applied to each element of a list value."""

    text: str
    low: float | None = None
    low_inclusive: bool = True
    high: float | None = None
    high_inclusive: bool = True
    choices: tuple[str, ...] | None = None

    @classmethod
    def parse(cls, text: str) -> Constraint | None:
        t = text.strip()
        if not t:
            return None
        if t.startswith("(") and t.endswith(")"):
            return cls(t, choices=tuple(c.strip() for c in t[1:-1].split(",")))
        m = _RANGE.match(t)
        if not m or (m.group(1) is None and m.group(3) is None):
            raise ConfigurationError(f"cannot read constraint {text!r} (expected e.g. 0<=x<=150, x<5, (a,b))")
        low = float(m.group(1)) if m.group(1) else None
        low_inc = m.group(2) != "<"
        op, num = m.group(3), m.group(4)
        high = high_inc = None
        if op in ("<=", "<"):
            high, high_inc = float(num), op == "<="
        elif op in (">=", ">"):  # x>=0 is a lower bound
            low, low_inc = float(num), op == ">="
        return cls(t, low, low_inc, high, True if high_inc is None else high_inc)

    def check(self, value: Any) -> str | None:
        """None when `value` satisfies the constraint, else why not."""
        items = value if isinstance(value, list | tuple) else [value]
        for v in items:
            if self.choices is not None:
                if str(v) not in self.choices:
                    return f"{v!r} is not one of {', '.join(self.choices)}"
                continue
            if isinstance(v, bool) or not isinstance(v, int | float):
                return f"{v!r} is not a number"
            if self.low is not None and (v < self.low or (v == self.low and not self.low_inclusive)):
                return f"{v} is outside {self.text}"
            if self.high is not None and (v > self.high or (v == self.high and not self.high_inclusive)):
                return f"{v} is outside {self.text}"
        return None


def _is_sequence_field(annotation: Any) -> bool:
    origin = typing.get_origin(annotation)
    return origin in (list, tuple) or annotation in (list, tuple)


class ConfigurationSets:
    """The named sets of one component instance (OpenRTM's ConfigAdmin), and where each value came from."""

    def __init__(self, model: type[ConfigModel], owner: str) -> None:
        self.model = model
        self.owner = owner
        self.sets: dict[str, dict[str, Any]] = {"default": {}}
        self.sources: dict[tuple[str, str], str] = {}
        self.widgets: dict[str, str] = {}
        self.constraints: dict[str, Constraint] = {}
        self.overrides: dict[str, Any] = {}
        self.file_active_set: str | None = None
        # Components that declare parameters in on_initialize (add_parameter, OpenRTM's bindParameter) load
        # their files before the names exist: names are then checked when the component has initialized.
        self.names_pending = False

    @property
    def names(self) -> list[str]:
        return list(self.model.model_fields)

    def _known(self, name: str, where: str) -> None:
        if name not in self.model.model_fields and not self.names_pending:
            raise ConfigurationError(
                f"{where}: {self.owner} has no configuration parameter {name!r}; "
                f"known: {', '.join(self.names) or '(none)'}"
            )

    # -- loading --------------------------------------------------------------------------------------
    def load(self, path: str | Path) -> None:
        """Load an OpenRTM `.conf` or a YAML (`.yaml`/`.yml`) configuration file."""
        path = Path(path)
        if not path.is_file():
            raise ConfigurationError(f"{self.owner}: configuration file {path} does not exist")
        if path.suffix in (".yaml", ".yml"):
            self._load_yaml(path)
        else:
            self._load_conf(path)

    def _load_conf(self, path: Path) -> None:
        props = read_properties(path)
        for key, value in props.values.items():
            where = props.where(key)
            if key == "configuration.active_config":
                self.file_active_set = value
                continue
            parts = key.split(".", 2)
            if parts[0] != "conf":
                continue  # other component keys (exec_cxt.*, port properties) are not configuration
            if len(parts) != 3:
                raise ConfigurationError(f"{where}: {key!r} is not conf.<set>.<name>")
            self._put(parts[1], parts[2], value, where)

    def _load_yaml(self, path: Path) -> None:
        """Every set of a YAML configuration file, read whole by the one bounded loader (an alias bomb in a set
        that is not active is refused here, not expanded later by `conf list`); each value keeps file:line."""
        doc = load_yaml(path, what="configuration file")
        data = {} if doc.data is None else doc.data
        if not isinstance(data, dict):
            raise ConfigurationError(f"{path}:{doc.line(())}: expected a mapping of configuration sets")
        for set_name, values in data.items():
            where = f"{path}:{doc.line((set_name,))}"
            if set_name == "configuration":
                if not isinstance(values, dict | None):
                    raise ConfigurationError(f"{where}: configuration must be a mapping (active_config: <set>)")
                active = (values or {}).get("active_config")
                self.file_active_set = None if active is None else str(active)
                continue
            if not isinstance(values, dict):
                raise ConfigurationError(f"{where}: set {set_name!r} must be a mapping of name: value")
            for name, value in values.items():
                self._put(str(set_name), str(name), value, f"{path}:{doc.line((set_name, name))}")

    def _put(self, set_name: str, name: str, value: Any, where: str) -> None:
        self._known(name, where)
        if set_name == "__widget__":
            self.widgets[name] = str(value)
        elif set_name == "__constraints__":
            try:
                c = Constraint.parse(str(value))
            except ConfigurationError as e:
                raise ConfigurationError(f"{where}: {e}") from None
            if c is not None:
                self.constraints[name] = c
            else:
                self.constraints.pop(name, None)
        else:
            self.sets.setdefault(set_name, {})[name] = value
            self.sources[(set_name, name)] = where

    def add_set(self, set_name: str, values: Mapping[str, Any], where: str = "") -> None:
        self.sets.setdefault(set_name, {})
        for name, value in values.items():
            self._put(set_name, name, value, where or f"set {set_name}")

    def set_override(self, name: str, value: Any, where: str = "override") -> None:
        self._known(name, where)
        self.overrides[name] = value
        self.sources[("(override)", name)] = where

    # -- resolving ------------------------------------------------------------------------------------
    def raw(self, set_name: str, extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
        if set_name not in self.sets:
            raise ConfigurationError(f"{self.owner}: no configuration set {set_name!r}; sets: {', '.join(self.sets)}")
        merged = dict(self.sets["default"])
        merged.update(self.sets[set_name])
        merged.update(self.overrides)
        merged.update(extra or {})
        return merged

    def convert(self, name: str, value: Any) -> Any:
        """OpenRTM's string → type conversion for one parameter (validated later by the model)."""
        annotation = self.model.model_fields[name].annotation
        if isinstance(value, str) and _is_sequence_field(annotation):
            return [v.strip() for v in value.split(",")] if value.strip() else []
        return value

    def add_parameter(self, name: str, annotation: Any, field: Any) -> None:
        """Declare one more parameter (a pydantic field, e.g. `param(...)`) after construction."""
        if name in self.model.model_fields:
            raise ConfigurationError(f"{self.owner}: parameter {name!r} is already declared")
        fields: dict[str, Any] = {name: (annotation, field)}
        self.model = create_model(self.model.__name__, __base__=self.model, **fields)

    def check_names(self) -> None:
        """After the names are complete: every name a set or override gives must exist (file:line)."""
        self.names_pending = False
        for (set_name, name), where in self.sources.items():
            if set_name != "(override)" and name not in self.model.model_fields:
                self._known(name, where)
        for name in self.overrides:
            self._known(name, self.sources.get(("(override)", name), "override"))

    def resolve(self, set_name: str, extra: Mapping[str, Any] | None = None) -> ConfigModel:
        """The validated values of `set_name` (+ overrides, + `extra`); raises ConfigurationError. While
        names are pending (before on_initialize of a component that adds parameters) unknown names wait."""
        raw = self.raw(set_name, extra)
        if self.names_pending:
            raw = {k: v for k, v in raw.items() if k in self.model.model_fields}
        values = {k: self.convert(k, v) for k, v in raw.items()}
        try:
            model = self.model(**values)
        except ValidationError as e:
            problems, names = [], []
            for err in e.errors():
                name = str(err["loc"][0]) if err["loc"] else "?"
                where = self._where(set_name, name, extra)
                problems.append(f"{name}={raw.get(name)!r}: {err['msg']}{where}")
                names.append(name)
            raise ConfigurationError(
                f"{self.owner}: set {set_name!r} refused: " + "; ".join(problems), tuple(names)
            ) from None
        for name, constraint in self.constraints.items():
            if name not in type(model).model_fields:  # names pending: its parameter is declared later
                continue
            why = constraint.check(getattr(model, name))
            if why:
                raise ConfigurationError(
                    f"{self.owner}: set {set_name!r} refused: {name}: {why} "
                    f"(__constraints__){self._where(set_name, name, extra)}",
                    (name,),
                )
        return model

    def _where(self, set_name: str, name: str, extra: Mapping[str, Any] | None) -> str:
        if extra and name in extra:
            return ""
        origin = self.origin(set_name, name)
        return f" (from {origin})" if origin else ""

    def origin(self, set_name: str, name: str) -> str:
        """Where the value `name` of `set_name` comes from ("file:line", "--set", ...; "" for the default):
        an override, else the set, else the default set."""
        for key in (("(override)", name), (set_name, name), ("default", name)):
            if key in self.sources:
                return self.sources[key]
        return ""

    def constraint_texts(self) -> dict[str, str]:
        """OpenRTM `__constraints__` per parameter: the declared bounds (`param(ge=…, le=…)`, Literal
        choices) as OpenRTM spells them, else a file's own constraint (both are enforced; `file_constraints` in
        `describe` keeps the file's)."""
        out = {name: c.text for name, c in self.constraints.items()}
        out.update({p.name: p.constraint for p in describe_parameters(self.model) if p.constraint})
        return out

    def describe(self) -> dict[str, Any]:
        return {
            "sets": {k: {n: str(v) for n, v in vals.items()} for k, vals in self.sets.items()},
            "overrides": {n: str(v) for n, v in self.overrides.items()},
            "constraints": self.constraint_texts(),
            "file_constraints": {n: c.text for n, c in self.constraints.items()},
            "widgets": dict(self.widgets),
        }
