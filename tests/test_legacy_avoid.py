"""The legacy avoid system (examples/legacy_avoid): imported, run on the simulator, each legacy component
beside its native counterpart, a mixed system, the LRF against a simulated URG; and the migration guide,
command by command."""

from __future__ import annotations

import asyncio
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

from components.hokuyo.simulated import SimulatedURG
from components.hokuyo.transport import register_memory_device, unregister_memory_device
from components.lrf_capture_urg import LRFCapture_URG
from idl_types import RTC
from rtcpy import DataFlowComponent, InPort, load_system, run
from rtcpy.cli import main as rtcpy_main
from rtcpy.openrtm.host import LegacyComponent
from rtcpy.openrtm.importer import import_system

from .conftest import ROOT

LEGACY = ROOT / "examples" / "legacy_avoid"


def workspace(tmp_path: Path) -> Path:
    """A place where system files in `systems/` find `../configs/` as in the repository."""
    (tmp_path / "systems").mkdir()
    (tmp_path / "configs").symlink_to(ROOT / "configs")
    return tmp_path


def run_to_goal(system_file: Path, report: Path | None = None) -> dict[str, Any]:
    """`rtcpy run --until goal` on the virtual clock: exit code 0 is the goal without a collision (fatal)."""
    extra = ["--report", str(report)] if report is not None else []
    code = rtcpy_main(["run", str(system_file), "--clock", "virtual", "--until", "goal", "--headless", *extra])
    assert code == 0
    if report is None:
        return {}
    data: dict[str, Any] = json.loads((report / "report.json").read_text())
    assert data["stopped_by"] == "PathFollower0: goal" and data["collisions"] == 0
    return data


def test_imported_system_reaches_the_goal(tmp_path: Path) -> None:
    ws = workspace(tmp_path)
    result = import_system(LEGACY / "avoid.xml", rtc_confs=[LEGACY / "rtc.conf"], output=ws / "systems" / "x.yaml")
    result.write()
    assert result.complete and len(result.spec.contexts) == 7  # one per OpenRTM execution context
    data = run_to_goal(ws / "systems" / "x.yaml", tmp_path / "report")
    assert set(data["components"].values()) == {"INACTIVE"}
    assert "STOP" in [s for _, s in data["states"]] and "AVOID" in [s for _, s in data["states"]]


def _compare_module() -> Any:
    spec = importlib.util.spec_from_file_location("legacy_avoid_compare", LEGACY / "compare.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_each_legacy_component_gives_the_native_outputs() -> None:
    """Same inputs, same outputs, datum by datum over a whole run (compare.py); the LRF is compared below."""
    result = _compare_module().compare(ROOT / "systems" / "avoid.yaml", LEGACY, skip=("LRFCapture_URG",))
    assert set(result) == {
        "Urg_to_Obstacles0.obstacle", "ObstacleMonitor0.out_vel_stp", "ObstacleMonitor0.obstacles_stp",
        "ObstacleMonitor0.out_vel_avd", "ObstacleMonitor0.obstacles_avd", "ObstacleMonitor0.state",
        "CollisionDetection0.out_vel", "ObstacleAvoidance0.out_vel",
    }  # fmt: skip
    for port, (native, legacy, identical) in result.items():
        assert native > 0 and identical, (port, native, legacy)


def test_mixed_system_reaches_the_goal(tmp_path: Path) -> None:
    ws = workspace(tmp_path)
    out = ws / "systems" / "mixed.yaml"
    maps = {"LRFCapture_URG": "LRFCapture_URG", "ObstacleAvoidance0": "ObstacleAvoidance"}  # an instance, a type
    result = import_system(LEGACY / "avoid.xml", rtc_confs=[LEGACY / "rtc.conf"], output=out, legacy_dirs=[LEGACY],
                           maps=maps)  # fmt: skip
    result.write()
    types = {n: c.type for n, c in result.spec.components.items()}
    assert types["ObstacleMonitor0"].startswith("openrtm:") and types["ObstacleAvoidance0"] == "ObstacleAvoidance"
    system = load_system(out)
    legacy = [n for n, c in system.components.items() if isinstance(c, LegacyComponent)]
    assert legacy == ["Urg_to_Obstacles0", "ObstacleMonitor0", "CollisionDetection0"]
    run_to_goal(out)


class Scans(DataFlowComponent):
    inp = InPort(RTC.TimedLongSeq)

    def on_initialize(self) -> None:
        self.scans: list[np.ndarray] = []

    def on_execute(self, ec_id: int) -> None:
        while self.inp.is_new():
            v = self.inp.read()
            assert v is not None
            self.scans.append(v.data)


RANGES = (np.arange(1081) * 7 + 300).astype(np.int64)


def test_legacy_lrf_gives_the_native_scans(tmp_path: Path) -> None:
    """Two simulated URGs with the same world: the legacy file reads one over a pseudo-terminal with pyserial,
    the native component the other; mode1, then a switch to mode2 at run time: same ranges, same LRFInfo."""
    pty = tmp_path / "urg-legacy"
    (tmp_path / "LRFCapture_URG.conf").write_text((LEGACY / "LRFCapture_URG.conf").read_text())
    legacy_ref = os.path.relpath(LEGACY / "LRFCapture_URG.py", tmp_path)
    f = tmp_path / "lrf.yaml"
    f.write_text(f"""name: lrf
contexts: {{main: {{type: periodic, rate: 40}}}}
components:
  Legacy0: {{type: 'openrtm:{legacy_ref}', config_file: LRFCapture_URG.conf, active_set: mode1,
             config: {{device_port: {pty}}}}}
  Native0: {{type: LRFCapture_URG, config_file: LRFCapture_URG.conf, active_set: mode1,
             config: {{device_port: mem-urg}}}}
  LegacyScans: {{type: 'tests.test_legacy_avoid:Scans'}}
  NativeScans: {{type: 'tests.test_legacy_avoid:Scans'}}
connections:
  - {{from: Legacy0.RangeData, to: LegacyScans.inp, properties: {{buffer_length: 1}}}}
  - {{from: Native0.RangeData, to: NativeScans.inp, properties: {{buffer_length: 1}}}}
""")

    async def main() -> list[tuple[Any, ...]]:
        urg_legacy, urg_native = SimulatedURG(ranges=lambda t: RANGES), SimulatedURG(ranges=lambda t: RANGES)
        await urg_legacy.open_pty(pty)
        register_memory_device("mem-urg", urg_native.memory_stream)
        system = load_system(f)
        seen = []
        try:
            await system.start()
            for mode in ("mode1", "mode2"):
                for name in ("Legacy0", "Native0"):
                    await system.components[name].activate_config_set(mode)
                    system.components[name.replace("0", "Scans")].scans.clear()
                for _ in range(200):
                    await asyncio.sleep(0.05)
                    if all(len(system.components[n].scans) >= 3 for n in ("LegacyScans", "NativeScans")):
                        break
                answers = []
                for name in ("Legacy0", "Native0"):
                    lrf = system.components[name].port("LRF")
                    answers.append(tuple([await lrf.call(op) for op in ("getTotalScanPoints", "getResolution",
                                                                         "getOffsetFOV")]))  # fmt: skip
                legacy, native = (system.components[n].scans[-1] for n in ("LegacyScans", "NativeScans"))
                seen.append((mode, legacy, native, *answers))
                assert system.components["Legacy0"].last_error is None
        finally:
            await system.stop()
            unregister_memory_device("mem-urg")
            await urg_legacy.close()
            await urg_native.close()
        return seen

    seen = run(main(), clock="virtual")
    for mode, legacy, native, legacy_info, native_info in seen:
        assert np.array_equal(legacy, native), mode
        assert legacy_info == native_info, mode
    (_, m1, _, info1, _), (_, m2, _, info2, _) = seen
    assert len(m1) == 721 and np.array_equal(m1, RANGES[180:901]) and info1[0] == 721
    assert len(m2) == 1081 and info2[0] == 1081
    assert isinstance(LRFCapture_URG, type)


# -- the migration guide --------------------------------------------------------------------------------------
def guide_commands() -> list[str]:
    """The commands of docs/migrating.md: every line of its ```sh blocks (comments and continuations joined)."""
    text = (ROOT / "docs" / "migrating.md").read_text()
    commands = []
    for block in re.findall(r"```sh\n(.*?)```", text, flags=re.S):
        for line in block.replace("\\\n", " ").splitlines():
            line = line.split(" # ")[0].strip()
            if line and not line.startswith("#"):
                commands.append(line)
    return commands


def test_every_command_of_the_migration_guide(tmp_path: Path) -> None:
    """Run in a copy of the repository's files, with `rtcpy` on PATH (the import/export verbs through
    `python -m rtcpy.openrtm` until rtcpy.cli wires them), on the virtual clock."""
    commands = guide_commands()
    assert len(commands) >= 6
    for d in ("examples", "configs", "systems"):
        shutil.copytree(ROOT / d, tmp_path / d, ignore=shutil.ignore_patterns("__pycache__"))
    bin_dir = tmp_path / ".bin"
    bin_dir.mkdir()
    (bin_dir / "rtcpy").write_text(f'#!/bin/sh\nexec "{sys.executable}" -m rtcpy.openrtm "$@"\n')
    (bin_dir / "rtcpy").chmod(0o755)
    (bin_dir / "python").symlink_to(sys.executable)
    env = {**os.environ, "PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}"}
    for command in commands:
        assert "--clock real" not in command and ("rtcpy run" not in command or "--clock virtual" in command)
        done = subprocess.run(command, shell=True, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, f"{command}\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
