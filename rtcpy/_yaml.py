"""YAML with line numbers: `load_yaml` returns plain Python data and a map from each value's path
(`("components", "Foo", "type")`) to its 1-based line, so every validation error can say `file:line`."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

__all__ = ["SourceError", "YamlDoc", "load_yaml"]

Path_ = tuple[str | int, ...]


class SourceError(Exception):
    """An error in a file, with where it is: `file:line: message`."""

    def __init__(self, file: str | Path, line: int | None, message: str) -> None:
        self.file, self.line, self.message = str(file), line, message
        super().__init__(f"{file}:{line}: {message}" if line else f"{file}: {message}")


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
