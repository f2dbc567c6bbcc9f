"""report.json lists the connectors that cross processes (BC7 finding 3): two rtcpy processes joined by the
real rtcon over corba_cdr, each run with ``--report``; after SIGTERM (the connectors closed by the stop) both
reports keep the connector with its counters, as build.py keeps an in-process connector once closed."""

from __future__ import annotations

import json
import os
import queue
import subprocess
import threading
from pathlib import Path
from typing import Any

from .. import zygote
from ..conftest import require_corba
from .conftest import ROOT, RunProcess, pipeline_file
from .test_front_data import connectors, wait_until


class ReportedRun(RunProcess):
    """``rtcpy run --headless FILE --report DIR``: RunProcess with the report written at the end."""

    def __init__(self, file: Path, report: Path) -> None:
        self.lines: list[str] = []
        self._new: queue.Queue[str] = queue.Queue()
        self.proc = subprocess.Popen(
            zygote.command("run", "--headless", str(file), "--report", str(report)),
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=dict(os.environ),
        )  # fmt: skip
        threading.Thread(target=self._read, daemon=True).start()


def test_both_reports_list_the_connector_between_two_processes(
    tmp_path: Path, rtshell: Any, name_server: Any
) -> None:
    require_corba()
    runs = {}
    for name, suffix in (("reportone", "0"), ("reporttwo", "B")):
        r = ReportedRun(pipeline_file(tmp_path, name, name_server.endpoint, suffix=suffix), tmp_path / name)
        runs[name] = r
    try:
        for r in runs.values():
            r.wait_for(r"CORBA: bound \w+\.rtc", count=3)
        ns = f"/{name_server.endpoint}"
        rtshell("rtcon", f"{ns}/Scaler0.rtc:out", f"{ns}/RecorderB.rtc:inp", "-i", "across")
        wait_until(lambda: (c := connectors("RecorderB", "reporttwo").get("across")) and c["stats"]["delivered"] >= 5)
    finally:
        codes = {name: r.stop() for name, r in runs.items()}
    assert codes == {"reportone": 0, "reporttwo": 0}, codes
    sent = json.loads((tmp_path / "reportone" / "report.json").read_text())["connectors"]
    got = json.loads((tmp_path / "reporttwo" / "report.json").read_text())["connectors"]
    assert sent["across"]["from"] == "Scaler0.out" and sent["across"]["to"] == "RecorderB.inp", sent
    assert got["across"]["from"] == "Scaler0.out" and got["across"]["stats"]["delivered"] >= 5, got
    assert sent["across"]["open"] is False and got["across"]["open"] is False
