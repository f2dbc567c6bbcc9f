"""What both recorders (`rtcpy run --record`: `recorder.Recorder`; `rtcpy record`: `remote.record_remote`) write
about the system besides its data, from the answers of the system service, however they reach it:

- `start_metadata`: the metadata records at the start (``rtcpy``, ``system_file``, ``configuration``);
- `snapshot_entry` / `changes_between`: the snapshot of each instance (lifecycle state, active set, values,
  connectors) and the runtime changes between two snapshots, for the ``/rtcpy/changes`` channel.

The in-process recorder asks the service directly, the remote one over the control socket; the verbs are the
same (`ls`, `conf`, `profile` alias `cat`, `ping`, `source`), so the two files say the same things in the same shape.
"""

from __future__ import annotations

import json
from typing import Any

__all__ = ["KEYS", "changes_between", "connectors_of", "rtcpy_version", "snapshot_entry", "start_metadata"]

KEYS = ("state", "active_set", "config", "connectors")  # what a change may be about, in this order


def rtcpy_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("rtcpy")
    except PackageNotFoundError:
        return "unknown"


def connectors_of(profile: dict[str, Any]) -> list[str]:
    """The connectors of an instance's OutPorts (its `profile`), as ``ID: FROM → TO``, sorted."""
    return sorted(
        f"{k['id']}: {k['from']} → {k['to']}"
        for p in profile.get("ports", [])
        if p.get("direction") == "out"
        for k in p.get("connectors", [])
        if isinstance(k, dict)
    )


def snapshot_entry(
    row: dict[str, Any], values: dict[str, Any] | None = None, profile: dict[str, Any] | None = None
) -> dict[str, Any]:
    """One instance's snapshot from its `ls` row, its configuration values (`conf`, optional) and its
    `profile` (optional: the connectors)."""
    entry: dict[str, Any] = {"state": row["state"], "active_set": row["active_set"]}
    if values is not None:
        entry["config"] = values
    if profile is not None:
        entry["connectors"] = connectors_of(profile)
    return entry


def changes_between(before: dict[str, Any], now: dict[str, Any]) -> list[dict[str, Any]]:
    """The changes from snapshot `before` to `now` ({instance: entry}), each ``{kind, instance, value, was}``;
    `before` is brought up to `now` (a key `now` lacks, as in a cheap poll without values, is no change)."""
    out = []
    for name, entry in now.items():
        seen = before.setdefault(name, {})
        for key in KEYS:
            if key in entry and seen.get(key) != entry[key]:
                out.append({"kind": key, "instance": name, "value": entry[key], "was": seen.get(key)})
                seen[key] = entry[key]
    return out


def start_metadata(
    *,
    system: str,
    file: str,
    text: str | None,
    text_error: str | None = None,
    clock: str,
    worlds: list[str],
    configuration: dict[str, dict[str, Any]],
    log_time: str,
) -> dict[str, dict[str, str]]:
    """The start-up metadata records of a recording: ``rtcpy`` (version, system, system_file, clock, world,
    what log and publish times are), ``system_file`` (name, text, and `error` when the system could not give
    its text: `text_error`) and ``configuration`` ({instance: JSON of {active_set, values}}). `file` and
    `text` are what the system serves (its `source` verb: the absolute path and the text as it was loaded,
    never the file at that path now); `worlds` are the ``world`` values of the instances' configurations."""
    system_file = {"name": file, "text": text or ""}
    if text is None:
        system_file["error"] = text_error or "the system gave no text"
    return {
        "rtcpy": {
            "version": rtcpy_version(),
            "system": system,
            "system_file": file,
            "clock": clock,
            "world": ", ".join(sorted(set(worlds))),
            "log_time": log_time,
            "publish_time": "ns of the datum's tm (RTC::Time), else the log time",
        },
        "system_file": system_file,
        "configuration": {
            name: json.dumps({"active_set": c["active_set"], "values": c["values"]})
            for name, c in configuration.items()
        },
    }
