"""YAML with line numbers: `load_yaml` returns plain Python data and a map from each value's path
(`("components", "Foo", "type")`) to its 1-based line, so every validation error can say `file:line`."""

from __future__ import annotations

import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ValidationError

M = TypeVar("M", bound=BaseModel)

__all__ = ["SourceError", "YamlDoc", "load_yaml"]

Path_ = tuple[str | int, ...]


class SourceError(Exception):
    """An error in a file, with where it is: `file:line: message`."""

    def __init__(self, file: str | Path, line: int | None, message: str) -> None:
        where = f"{file}:{line}: " if line else f"{file}: "
        message = message.removeprefix(where)  # a message that already says where (from a lower layer)
        self.file, self.line, self.message = str(file), line, message
        super().__init__(where + message)


@dataclass
class YamlDoc:
    file: Path
    data: Any
    lines: dict[Path_, int]

    def line(self, path: Path_) -> int | None:
        """The line of `path`, or of its nearest ancestor that has one."""
        p = tuple(path)
        while p:
            if p in self.lines:
                return self.lines[p]
            p = p[:-1]
        return self.lines.get((), 1)

    def error(self, path: Path_, message: str) -> SourceError:
        return SourceError(self.file, self.line(path), message)

    def validate(self, model: type[M]) -> M:
        """`model.model_validate(data)`, with the first problem as a SourceError at its line."""
        try:
            return model.model_validate(self.data)
        except ValidationError as e:
            raise self._source_error(model, e) from None

    def _source_error(self, model: type[BaseModel], e: ValidationError) -> SourceError:
        errors = e.errors()
        err = next((x for x in errors if x["type"] == "extra_forbidden"), errors[0])  # a typo explains the rest
        loc = tuple(err["loc"])
        where = ".".join(str(p) for p in loc) or "(top)"
        if err["type"] == "extra_forbidden":
            parent = ".".join(map(str, loc[:-1])) or "the top level"
            msg = f"unknown key {loc[-1]!r} in {parent}; expected one of: {', '.join(expected_keys(model, loc))}"
        elif err["type"] == "missing":
            msg = f"missing key {where}"
        else:
            msg = f"{where}: {err['msg']} (found {err.get('input')!r})"
        more = len(e.errors()) - 1
        if more:
            msg += f" (and {more} more problem{'s' if more > 1 else ''})"
        return self.error(loc, msg)


def expected_keys(root: type[BaseModel], loc: tuple[Any, ...]) -> list[str]:
    """The keys allowed where the unknown key `loc[-1]` was found."""
    model: Any = root
    skip = False  # the next part is a dict key or list index of a container field
    for part in loc[:-1]:
        if skip or isinstance(part, int):
            skip = False
            continue
        f = model.model_fields.get(part)
        if f is None:
            return []
        ann = f.annotation
        inner = [a for a in typing.get_args(ann) if isinstance(a, type) and issubclass(a, BaseModel)]
        if inner:
            model, skip = inner[0], typing.get_origin(ann) in (dict, list)
        elif isinstance(ann, type) and issubclass(ann, BaseModel):
            model = ann
        else:
            return []
    return [f.alias or n for n, f in model.model_fields.items()]


def load_yaml(file: str | Path) -> YamlDoc:
    file = Path(file)
    try:
        text = file.read_text(encoding="utf-8")
    except OSError as e:
        raise SourceError(file, None, f"cannot read: {e.strerror}") from None
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        context = ""
        if e.context and e.context_mark is not None:
            context = f" ({e.context} at line {e.context_mark.line + 1})"
        raise SourceError(file, mark.line + 1 if mark else None, f"not valid YAML: {e.problem}{context}") from None
    lines: dict[Path_, int] = {}
    if node is None:
        return YamlDoc(file, None, {(): 1})
    data = _convert(node, (), lines, file)
    return YamlDoc(file, data, lines)


def _convert(node: yaml.Node, path: Path_, lines: dict[Path_, int], file: Path) -> Any:
    lines[path] = node.start_mark.line + 1
    if isinstance(node, yaml.MappingNode):
        out: dict[Any, Any] = {}
        for k, v in node.value:
            if not isinstance(k, yaml.ScalarNode):
                raise SourceError(file, k.start_mark.line + 1, "a key must be a plain value")
            key = _scalar(k)
            if key in out:
                raise SourceError(file, k.start_mark.line + 1, f"duplicate key {key!r}")
            out[key] = _convert(v, (*path, key), lines, file)
            lines[(*path, key)] = k.start_mark.line + 1
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_convert(v, (*path, i), lines, file) for i, v in enumerate(node.value)]
    return _scalar(node)


def _scalar(node: yaml.Node) -> Any:
    loader = yaml.SafeLoader("")
    try:
        return loader.construct_object(node, deep=True)
    finally:
        loader.dispose()
