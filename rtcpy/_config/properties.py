"""Reader of OpenRTM's property files (`rtc.conf`, component `.conf`): `key: value` or `key = value` lines,
`#` and `!` comments, a trailing backslash continues a line (as `coil::Properties::load`).

Every value keeps the line it came from, so errors can say `file:line`. The file is read by `read_source`
(size checked before reading, UTF-8) and every dimension is bounded, so a hostile file costs linear time and
bounded memory; the real files (OpenRTM's annotated `rtc.conf.sample`: 49 KB, 92 keys, lines up to 131
characters, continued lines only in comments) are far inside:

| bound | value |
|---|---|
| `MAX_CONF_BYTES` | 1 MiB for the file |
| `MAX_CONF_LINE_CHARS` | 16,384 characters in one logical line (continuations joined) |
| `MAX_CONF_CONTINUATIONS` | 100 physical lines in one logical line |
| `MAX_CONF_KEYS` | 10,000 distinct keys |

Line ends are `\n`, `\r\n` or `\r` (as Python's universal newlines). A backslash on the last line continues
into the end of the file: the value read so far is kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from .yaml import MAX_CONF_BYTES, SourceError, read_source

__all__ = ["PropertyFile", "RtcConf", "read_properties", "read_rtc_conf"]

MAX_CONF_LINE_CHARS = 16_384
MAX_CONF_CONTINUATIONS = 100
MAX_CONF_KEYS = 10_000


@dataclass(frozen=True)
class PropertyFile:
    path: Path
    values: dict[str, str]
    lines: dict[str, int]

    def where(self, key: str) -> str:
        return f"{self.path}:{self.lines.get(key, 0)}"


def read_properties(path: str | Path, what: str = ".conf file") -> PropertyFile:
    """The keys and values of an OpenRTM property file, each with the line its key is on.

    Raises SourceError (file:line) for a file or line beyond the bounds above, or bytes that are not UTF-8."""
    path = Path(path)
    text = read_source(path, MAX_CONF_BYTES, what).removeprefix("\ufeff")  # a BOM (Windows editors)
    values: dict[str, str] = {}
    lines: dict[str, int] = {}
    for start, line in _logical_lines(path, text):
        key, value = _split(line)
        if not key:
            continue
        if key not in values and len(values) >= MAX_CONF_KEYS:
            raise SourceError(path, start, f"more than {MAX_CONF_KEYS} keys in one file")
        values[key] = value
        lines[key] = start
    return PropertyFile(path, values, lines)


def _logical_lines(path: Path, text: str) -> list[tuple[int, str]]:
    """(first line number, text) of each non-comment line, backslash continuations joined."""
    out: list[tuple[int, str]] = []
    pending: list[str] = []
    size = start = 0
    for lineno, raw in enumerate(text.replace("\r\n", "\n").replace("\r", "\n").split("\n"), 1):
        line = raw.lstrip() if pending else raw.strip()
        if not pending:
            if not line or line[0] in "#!":
                continue
            start = lineno
        size += len(line)
        if size > MAX_CONF_LINE_CHARS:
            raise SourceError(
                path, start, f"a line longer than {MAX_CONF_LINE_CHARS} characters (with its continuations)"
            )
        if line.endswith("\\") and not line.endswith("\\\\"):
            if len(pending) >= MAX_CONF_CONTINUATIONS - 1:
                raise SourceError(path, start, f"a line continued over more than {MAX_CONF_CONTINUATIONS} lines")
            pending.append(line[:-1])
            continue
        out.append((start, "".join(pending) + line))
        pending, size = [], 0
    if pending:  # a backslash on the last line: keep what was read
        out.append((start, "".join(pending)))
    return out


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
    periodic_priority: int | None = None  # exec_cxt.periodic.priority (or exec_cxt.priority): SCHED_FIFO 1–99, 0 off
    periodic_cpu_affinity: tuple[int, ...] | None = None  # exec_cxt.periodic.cpu_affinity (or exec_cxt.…): CPUs
    periodic_cpu_dma_latency: int | None = None  # exec_cxt.periodic.cpu_dma_latency [µs]: PM QoS request (rtcpy's)
    periodic_spin_us: int | None = None  # exec_cxt.periodic.spin_us [µs]: busy wait before a deadline (rtcpy's)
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


def _realtime_keys(props: PropertyFile) -> tuple[int | None, tuple[int, ...] | None]:
    """The periodic contexts' real-time scheduling keys (None: not given). OpenRTM-aist names them both ways:
    `exec_cxt.periodic.priority` (RTPreemptEC) and `exec_cxt.priority`, `exec_cxt.cpu_affinity` (the manager's
    defaults, read by PeriodicExecutionContext); the `exec_cxt.periodic.` one wins where both are given. A value
    out of bounds is a SourceError at its line, naming the bound."""
    from .._core.waker import MAX_PRIORITY, RealtimeScheduling

    def pick(name: str) -> str | None:
        for key in (f"exec_cxt.periodic.{name}", f"exec_cxt.{name}"):
            if key in props.values:
                return key
        return None

    priority = cpus = None
    if key := pick("priority"):
        text = props.values[key].strip()
        try:
            if not (text.isdecimal() and len(text) <= 3):
                raise ValueError(f"an integer in [0, {MAX_PRIORITY}] (0: normal scheduling, 1–99: SCHED_FIFO)")
            priority = RealtimeScheduling(int(text)).priority
        except ValueError as e:
            raise SourceError(props.path, props.lines[key], f"{key} {text!r}: {e}") from None
    if key := pick("cpu_affinity"):
        try:
            cpus = RealtimeScheduling(0, RealtimeScheduling.parse_cpus(props.values[key])).cpu_affinity
        except ValueError as e:
            raise SourceError(props.path, props.lines[key], f"{key}: {e}") from None
    return priority, cpus


def _precision_keys(props: PropertyFile) -> tuple[int | None, int | None]:
    """rtcpy's own keys of a periodic context's wake-up (None: not given): `exec_cxt.periodic.cpu_dma_latency`
    [µs] and `exec_cxt.periodic.spin_us` [µs]. A value out of bounds is a SourceError at its line, naming it."""
    from .._core.waker import MAX_DMA_LATENCY_US, MAX_SPIN_US, WakePrecision

    found: list[int | None] = []
    for name, bound in (("cpu_dma_latency", MAX_DMA_LATENCY_US), ("spin_us", MAX_SPIN_US)):
        key = f"exec_cxt.periodic.{name}"
        if key not in props.values:
            found.append(None)
            continue
        try:
            found.append(WakePrecision.parse_int(key, props.values[key], bound))
        except ValueError as e:
            raise SourceError(props.path, props.lines[key], str(e)) from None
    return found[0], found[1]


def read_rtc_conf(path: str | Path) -> RtcConf:
    """The keys of `path` that rtcpy uses; a rate outside [MIN_RATE, MAX_RATE] is a SourceError at its line."""
    from .._core.context import MAX_RATE, MIN_RATE

    props = read_properties(path, "rtc.conf")
    v = props.values
    rate = None
    if "exec_cxt.periodic.rate" in v:
        text = v["exec_cxt.periodic.rate"]
        try:
            rate = float(text)
        except ValueError:
            rate = math.nan
        if not (math.isfinite(rate) and MIN_RATE <= rate <= MAX_RATE):
            raise SourceError(
                props.path,
                props.lines["exec_cxt.periodic.rate"],
                f"exec_cxt.periodic.rate {text!r} is not a number in [{MIN_RATE:g}, {MAX_RATE:g}] [Hz]",
            )
    priority, cpus = _realtime_keys(props)
    latency, spin = _precision_keys(props)
    config_files = {}
    for key, value in v.items():
        parts = key.split(".")
        if len(parts) == 3 and parts[2] == "config_file" and value:
            config_files[parts[1]] = (props.path.parent / value).resolve()
    return RtcConf(
        path=props.path,
        periodic_rate=rate,
        periodic_priority=priority,
        periodic_cpu_affinity=cpus,
        periodic_cpu_dma_latency=latency,
        periodic_spin_us=spin,
        config_files=config_files,
        logger_enable=v.get("logger.enable", "YES").upper() in ("YES", "TRUE", "ON", "1"),
        logger_level=v.get("logger.log_level", "INFO"),
        logger_file=v.get("logger.file_name", ""),
    )
