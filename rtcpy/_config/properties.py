"""Reader of OpenRTM's property files (`rtc.conf`, component `.conf`): `key: value` or `key = value` lines,
`#` and `!` comments, a trailing backslash continues a line (as `coil::Properties::load`).

Every value keeps the line it came from, so errors can say `file:line`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["PropertyFile", "RtcConf", "read_properties", "read_rtc_conf"]


@dataclass(frozen=True)
class PropertyFile:
    path: Path
    values: dict[str, str]
    lines: dict[str, int]

    def where(self, key: str) -> str:
        return f"{self.path}:{self.lines.get(key, 0)}"


def read_properties(path: str | Path) -> PropertyFile:
    path = Path(path)
    values: dict[str, str] = {}
    lines: dict[str, int] = {}
    pending = ""
    start = 0
    for lineno, raw in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        line = raw.strip() if not pending else raw.lstrip()
        if not pending:
            if not line or line[0] in "#!":
                continue
            start = lineno
        if line.endswith("\\") and not line.endswith("\\\\"):
            pending += line[:-1]
            continue
        line, pending = pending + line, ""
        key, value = _split(line)
        if key:
            values[key] = value
            lines[key] = start
    if pending:
        key, value = _split(pending)
        if key:
            values[key] = value
            lines[key] = start
    return PropertyFile(path, values, lines)


def _split(line: str) -> tuple[str, str]:
    cut = [i for i in (line.find(":"), line.find("=")) if i >= 0]
    if not cut:
        return line.strip(), ""
    i = min(cut)
    return line[:i].strip(), line[i + 1 :].strip()


@dataclass(frozen=True)
class RtcConf:
    """The keys of an OpenRTM `rtc.conf` that rtcpy uses."""

    path: Path
    periodic_rate: float | None = None  # exec_cxt.periodic.rate [Hz]
    config_files: dict[str, Path] = field(default_factory=dict)  # component type → conf file
    logger_enable: bool = True
    logger_level: str = "INFO"
    logger_file: str = ""

    @property
    def logger_files(self) -> list[str]:
        """logger.file_name's files (OpenRTM's `%p` is the process id; stdout/stderr are the console)."""
        import os

        names = [n.strip().replace("%p", str(os.getpid())) for n in self.logger_file.split(",")]
        return [str(self.path.parent / n) for n in names if n and n not in ("stdout", "stderr")]

    @property
    def log_level(self) -> str:
        """OpenRTM's level names mapped to Python's."""
        return {
            "SILENT": "CRITICAL",
            "FATAL": "CRITICAL",
            "ERROR": "ERROR",
            "WARN": "WARNING",
            "INFO": "INFO",
            "DEBUG": "DEBUG",
            "TRACE": "DEBUG",
            "VERBOSE": "DEBUG",
            "PARANOID": "DEBUG",
        }.get(self.logger_level.upper(), "INFO")


def read_rtc_conf(path: str | Path) -> RtcConf:
    props = read_properties(path)
    v = props.values
    rate = None
    if "exec_cxt.periodic.rate" in v:
        try:
            rate = float(v["exec_cxt.periodic.rate"])
        except ValueError:
            raise ValueError(
                f"{props.where('exec_cxt.periodic.rate')}: exec_cxt.periodic.rate "
                f"{v['exec_cxt.periodic.rate']!r} is not a number"
            ) from None
    config_files = {}
    for key, value in v.items():
        parts = key.split(".")
        if len(parts) == 3 and parts[2] == "config_file" and value:
            config_files[parts[1]] = (props.path.parent / value).resolve()
    return RtcConf(
        path=props.path,
        periodic_rate=rate,
        config_files=config_files,
        logger_enable=v.get("logger.enable", "YES").upper() in ("YES", "TRUE", "ON", "1"),
        logger_level=v.get("logger.log_level", "INFO"),
        logger_file=v.get("logger.file_name", ""),
    )
