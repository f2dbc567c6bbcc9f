"""What a system is, before anything is built: `SystemSpec`, and where each part of it came from.

    parse_system(file) → (SystemSpec, SourceMap)          from YAML (the one loader, lines kept)
    SystemSpec(name=..., components={...}, ...)           from code (the legacy importer builds one)
    build_system(spec, source, ...) → System              (build.py)

A `SourceMap` answers "which file and line does this part come from" for error messages; a spec built from
code has an empty one (messages then name the spec's path, e.g. `components.Foo.type`).

Validation collects every problem of a file (`SpecErrors`), each with its line, instead of stopping at the
first: `rtcpy check` prints them all.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from .._config.yaml import SourceError, YamlDoc, expected_keys, load_yaml
from .._core.context import MAX_RATE, MIN_RATE
from .._core.waker import MAX_CPU, MAX_DMA_LATENCY_US, MAX_PRIORITY, MAX_SPIN_US

__all__ = [
    "ComponentSpec",
    "ConnectionSpec",
    "ContextSpec",
    "CorbaSpec",
    "ServiceSpec",
    "SourceMap",
    "SpecErrors",
    "SystemSpec",
    "parse_system",
]

MAX_NAME = 64  # a system's name becomes a socket and a directory name: AF_UNIX paths are short
# An instance name (a `components:` key), as OpenRTM's instance names: letters, digits, `_` and `-`, not
# starting with `-` (it would read as an option: `rtcpy act -x`); no `.` (it separates INST.PORT), no markup,
# no spaces. At most MAX_NAME characters, as a system's name (it names files: recordings, reports).
INSTANCE_NAME = r"^[A-Za-z0-9_][A-Za-z0-9_-]*$"
InstanceName = Annotated[str, Field(pattern=INSTANCE_NAME, max_length=MAX_NAME)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", populate_by_name=True, allow_inf_nan=False)


class ContextSpec(_Strict):
    type: Literal["periodic", "stepped"] = "periodic"
    rate: float | None = Field(
        default=None, ge=MIN_RATE, le=MAX_RATE, description="[Hz]; default exec_cxt.periodic.rate or 40"
    )
    priority: int | None = Field(
        default=None, ge=0, le=MAX_PRIORITY, strict=True,
        description=(
            "SCHED_FIFO priority of the loop thread while the context runs on the real clock, 1 (lowest) to 99; "
            "0: normal scheduling; default exec_cxt.periodic.priority or 0. Refused with a warning where the "
            "system does not permit it (not root, no CAP_SYS_NICE): the context runs at normal priority"
        ),
    )  # fmt: skip
    cpu_affinity: list[Annotated[int, Field(ge=0, le=MAX_CPU, strict=True)]] | None = Field(
        default=None, max_length=MAX_CPU + 1,
        description="CPU numbers the loop thread may run on; default exec_cxt.periodic.cpu_affinity or all",
    )  # fmt: skip
    cpu_dma_latency: int | None = Field(
        default=None, ge=0, le=MAX_DMA_LATENCY_US, strict=True,
        description=(
            "[µs] PM QoS request held while the context runs on the real clock (/dev/cpu_dma_latency, as "
            "cyclictest): no CPU of the machine enters an idle state slower to leave than this; 0: idle CPUs poll "
            "instead of halting (the whole machine burns its idle time meanwhile); default "
            "exec_cxt.periodic.cpu_dma_latency or none. Refused with a warning where the file is absent or not "
            "permitted (root): the context runs on without it"
        ),
    )  # fmt: skip
    spin_us: int | None = Field(
        default=None, ge=0, le=MAX_SPIN_US, strict=True,
        description=(
            "[µs] wake this long before each deadline and busy-wait the rest (at most half the period): at most "
            "that much CPU a cycle, on the real clock only; 0: no busy wait; default exec_cxt.periodic.spin_us or 0"
        ),
    )  # fmt: skip


class ComponentSpec(_Strict):
    type: str = Field(max_length=512)
    context: str | None = Field(default=None, max_length=128)
    config_file: str | None = Field(default=None, max_length=4096)
    active_set: str | None = Field(default=None, max_length=128)
    config: dict[str, Any] = Field(default_factory=dict)


class ConnectionSpec(_Strict):
    from_: str = Field(alias="from", max_length=256)
    to: str = Field(max_length=256)
    properties: dict[str, Any] = Field(default_factory=dict)
    id: str | None = Field(
        default=None, max_length=128,
        description=(
            "connector id; default a uuid5 of the system, both ends and the rank among the connections between "
            "the same two ports (as rtcpy export writes): swapping two such connections swaps their ids, "
            "inserting one shifts the later ones; a connection to another process gets a fresh uuid1 each run"
        ),
    )  # fmt: skip
    name: str | None = Field(default=None, max_length=256)


class ServiceSpec(_Strict):
    provider: str = Field(max_length=256)
    consumer: str = Field(max_length=256)


class CorbaSpec(_Strict):
    """``corba:``: register every instance on CORBA naming services (rtc.conf's key names accepted too).
    Loopback unless the file says otherwise: CORBA has no authentication."""

    nameservers: list[Annotated[str, Field(max_length=256)]] = Field(
        default_factory=lambda: ["127.0.0.1:2809"], alias="corba.nameservers", max_length=16,
        description="host[:port] of each naming service (port 2809 by default)",
    )
    endpoint: str = Field(
        default="127.0.0.1", alias="corba.endpoints", max_length=256,
        description="host[:port] the servants listen on (a free port by default)",
    )
    naming_format: str = Field(default="%n.rtc", alias="naming.formats", max_length=256)
    naming_check: float = Field(
        default=10.0, ge=0.1, le=3600, alias="naming.update.interval",
        description="[s] between two checks that every name is still bound (rebound if a name server forgot it)",
    )


class SystemSpec(_Strict):
    # the name names the control socket (AF_UNIX paths are short) and a directory: no leading dot
    name: str = Field(pattern=r"^[A-Za-z0-9_-][A-Za-z0-9_.-]*$", max_length=MAX_NAME)
    rtc_conf: str | None = Field(default=None, max_length=4096)
    contexts: dict[str, ContextSpec] = Field(default_factory=dict)
    components: dict[InstanceName, ComponentSpec]
    connections: list[ConnectionSpec] = Field(default_factory=list)
    services: list[ServiceSpec] = Field(default_factory=list)
    activation_order: list[str] | None = None
    corba: CorbaSpec | None = None  # rtcpy.corba's front end (the corba extra)


def virtual_clock_refusal(spec: SystemSpec) -> str | None:
    """Why `spec` cannot run on the virtual clock, or None: CORBA peers (other processes, other hosts) live
    in real time, so a `corba:` section or a `corba_cdr` connection needs ``--clock real``."""
    if spec.corba is not None:
        return (
            f"system {spec.name} has a corba: section; CORBA peers run on the real clock, so --clock virtual "
            "cannot be used (drop --clock virtual, or the corba: section)"
        )
    for i, cn in enumerate(spec.connections):
        kind = cn.properties.get("dataport.interface_type", cn.properties.get("interface_type"))
        if kind == "corba_cdr":
            return (
                f"connections[{i}] ({cn.from_} -> {cn.to}) is a corba_cdr connector; CORBA connectors run on the "
                "real clock, so --clock virtual cannot be used"
            )
    return None


Path_ = tuple[str | int, ...]


@dataclass
class SourceMap:
    """Where the parts of a spec came from: a file and the line of each path (`("components", "A0", "type")`)."""

    file: Path | None = None
    lines: dict[Path_, int] = field(default_factory=dict)
    text: str | None = None  # the file's text as it was read (what the system serves its recorders)

    @classmethod
    def of(cls, doc: YamlDoc) -> SourceMap:
        return cls(doc.file, doc.lines, doc.text)

    def line(self, path: Path_) -> int | None:
        p = tuple(path)
        while p:
            if p in self.lines:
                return self.lines[p]
            p = p[:-1]
        return self.lines.get(())

    def error(self, path: Path_, message: str) -> SourceError:
        if self.file is None:  # built from code: say which part of the spec
            where = ".".join(str(p) for p in path) or "spec"
            return SourceError("<spec>", None, f"{where}: {message}")
        return SourceError(self.file, self.line(path), message)


class SpecErrors(SourceError):
    """Every problem found in one file; `problems` are SourceErrors in file order."""

    def __init__(self, problems: list[SourceError]) -> None:
        problems = sorted(problems, key=lambda e: (e.line or 0))
        self.problems = problems
        first = problems[0]
        super().__init__(first.file, first.line, first.message)
        self.args = ("\n".join(str(p) for p in problems),)

    def __str__(self) -> str:
        return "\n".join(str(p) for p in self.problems)


class Problems:
    """Collects SourceErrors; `raise_if_any` raises them together."""

    def __init__(self) -> None:
        self.items: list[SourceError] = []

    def add(self, e: SourceError) -> None:
        if isinstance(e, SpecErrors):
            self.items.extend(e.problems)
        else:
            self.items.append(e)

    def __bool__(self) -> bool:
        return bool(self.items)

    def raise_if_any(self) -> None:
        if self.items:
            raise SpecErrors(self.items) if len(self.items) > 1 else self.items[0]


def validation_problems(model: type[BaseModel], e: ValidationError, source: SourceMap) -> list[SourceError]:
    """One SourceError per pydantic error, at its line."""
    out = []
    for err in e.errors():
        loc = tuple(err["loc"])
        where = ".".join(str(p) for p in loc) or "(top)"
        if err["type"] == "extra_forbidden":
            parent = ".".join(map(str, loc[:-1])) or "the top level"
            msg = f"unknown key {loc[-1]!r} in {parent}; expected one of: {', '.join(expected_keys(model, loc))}"
        elif err["type"] == "missing":
            msg = f"missing key {where}"
        else:
            msg = f"{where}: {err['msg']} (found {err.get('input')!r})"
        out.append(source.error(loc, msg))
    return out


def parse_system(file: str | Path) -> tuple[SystemSpec, SourceMap]:
    """Read and validate a system file's shape; SpecErrors lists every problem with its line."""
    doc = load_yaml(file)
    source = SourceMap.of(doc)
    if not isinstance(doc.data, dict):
        raise doc.error((), "a system file is a mapping with name, contexts, components, connections")
    try:
        return SystemSpec.model_validate(doc.data), source
    except ValidationError as e:
        problems = Problems()
        for p in validation_problems(SystemSpec, e, source):
            problems.add(p)
        problems.raise_if_any()
        raise  # unreachable
