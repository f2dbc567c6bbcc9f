"""The legacy avoid system (examples/legacy_avoid): imported, run on the simulator, each legacy component
beside its native counterpart, a mixed system, the LRF against a simulated URG; and the migration guide,
command by command."""

from __future__ import annotations

import asyncio
import os
import re
import runpy
import shlex
import shutil
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rtcpy import DataFlowComponent, InPort, load_system, run
from rtcpy.openrtm.cli import main as openrtm_cli
from rtcpy.openrtm.host import LegacyComponent
from rtcpy.openrtm.importer import import_system
from rtcpy_components.hokuyo.simulated import SimulatedURG
from rtcpy_components.hokuyo.transport import register_memory_device, unregister_memory_device
from rtcpy_components.lrf_capture_urg import LRFCapture_URG
from rtcpy_idl import RTC

from .conftest import ROOT

LEGACY = ROOT / "examples" / "legacy_avoid"


def workspace(tmp_path: Path) -> Path:
    """A place where system files in `systems/` find `../configs/` as in the repository."""
    (tmp_path / "systems").mkdir()
    (tmp_path / "configs").symlink_to(ROOT / "configs")
    return tmp_path


def test_imported_system_is_complete(tmp_path: Path) -> None:
    """The import of the guide's step 1 (avoid.xml with its rtc.conf, no legacy files) maps everything, one
    context per OpenRTM execution context. Its run to the goal (through STOP and AVOID) is judged where the
    guide runs it: test_every_command_of_the_migration_guide[legacy_avoid.yaml] (it was run twice)."""
    ws = workspace(tmp_path)
    result = import_system(LEGACY / "avoid.xml", rtc_confs=[LEGACY / "rtc.conf"], output=ws / "systems" / "x.yaml")
    result.write()
    assert result.complete and len(result.spec.contexts) == 7  # one per OpenRTM execution context
    assert load_system(ws / "systems" / "x.yaml").components.keys() == result.spec.components.keys()


def test_mixed_system_maps_an_instance_and_a_type(tmp_path: Path) -> None:
    """`maps` takes an instance name (ObstacleAvoidance0) and a type name (LRFCapture_URG), and beats
    `legacy_dirs`: the other three run their legacy files. (That a system of legacy files, threads and worker
    pump, runs the same twice is judged on the guide's legacy_files.yaml, all four legacy, in
    test_every_command_of_the_migration_guide: this test ran its own system to the goal twice.)"""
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
def guide_blocks() -> list[list[str]]:
    """The commands of docs/migrating.md: every line of its ```sh blocks (comments and continuations joined),
    block by block."""
    text = (ROOT / "docs" / "migrating.md").read_text()
    blocks = []
    for block in re.findall(r"```sh\n(.*?)```", text, flags=re.S):
        commands = []
        for line in block.replace("\\\n", " ").splitlines():
            line = line.split(" # ")[0].strip()
            if line and not line.startswith("#"):
                commands.append(line)
        blocks.append(commands)
    return blocks


def guide_commands() -> list[str]:
    return [command for block in guide_blocks() for command in block]


def guide_chains() -> list[list[str]]:
    """The guide's blocks joined where a block names a file that an earlier one writes (`-o FILE`), each chain
    in the guide's order: the chains need nothing of each other, so each runs as a test of its own (the two
    test processes share them)."""
    blocks = guide_blocks()
    chain_of = list(range(len(blocks)))  # block -> the first block of its chain
    for later, block in enumerate(blocks):
        names = {arg for command in block for arg in shlex.split(command)}
        for earlier in range(later):
            written = {argv[i + 1] for argv in map(shlex.split, blocks[earlier]) for i, a in enumerate(argv[:-1])
                       if a == "-o"}  # fmt: skip
            if written & names:
                chain_of[later] = chain_of[earlier]
    firsts = sorted(set(chain_of))
    return [[c for b, block in enumerate(blocks) if chain_of[b] == first for c in block] for first in firsts]


def _chain_id(chain: list[str]) -> str:
    """The chain's first output file, or its script: `legacy_avoid.yaml`, `compare.py`, ..."""
    argv = shlex.split(chain[0])
    named = argv[argv.index("-o") + 1] if "-o" in argv else argv[1]
    return Path(named).name


def test_the_guide_chains_hold_every_command_once_in_order() -> None:
    commands, chains = guide_commands(), guide_chains()
    assert len(commands) >= 10 and len(chains) >= 3
    assert sorted(c for chain in chains for c in chain) == sorted(commands)
    for chain in chains:
        assert [c for c in commands if c in chain] == chain  # the guide's order within a chain
    assert "rtcpy check systems/legacy_avoid.yaml" in next(ch for ch in chains if _chain_id(ch) == "legacy_avoid.yaml")


def watch_runs(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    """The systems that `rtcpy run` loads from now on (the real ones: `load_system` is wrapped, not replaced),
    so the test judges a guide run from the system itself, not only from its exit code."""
    from rtcpy._front import runner

    loaded: list[Any] = []
    real = runner.load_system

    def load(*args: Any, **kwargs: Any) -> Any:
        loaded.append(real(*args, **kwargs))
        return loaded[-1]

    monkeypatch.setattr(runner, "load_system", load)
    return loaded


def judge_run(ran: list[Any], name: str) -> Any:
    """A guide run (`--until goal`) reached the goal without a collision and no component has an error; the
    first system (legacy_avoid.yaml: rtcpy's components, the legacy wiring) went through STOP and AVOID. The
    system that ran."""
    assert len(ran) == 1, f"{name}: {len(ran)} systems loaded"
    system = ran.pop()
    assert [e["event"] for e in system.events if e["event"] in ("goal", "collision")] == ["goal"], name
    assert all(c.last_error is None for c in system.components.values()), name
    if name == "legacy_avoid.yaml":
        states = [s for _, s in system.components["ObstacleMonitor0"].history]
        assert "STOP" in states and "AVOID" in states
    return system


@pytest.mark.parametrize("chain", guide_chains(), ids=_chain_id)
def test_every_command_of_the_migration_guide(chain: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                             capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    """Each command of the guide, in a copy of the repository's files, in this process (`rtcpy` through
    `rtcpy.openrtm.cli.main`, which also takes import/export until rtcpy.cli wires them; `python FILE` through
    runpy), on the virtual clock; one chain of blocks per test. The compare step is the test that every legacy
    component gives the native outputs over a whole run."""
    for d in ("examples", "configs", "systems"):
        shutil.copytree(ROOT / d, tmp_path / d, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.chdir(tmp_path)
    ran = watch_runs(monkeypatch)
    for command in chain:
        argv = shlex.split(command)
        assert "--clock real" not in command and (argv[:2] != ["rtcpy", "run"] or "--clock virtual" in command)
        capsys.readouterr()
        if argv[0] == "rtcpy":
            code = openrtm_cli(argv[1:])
        else:
            assert argv[0] == "python", command
            monkeypatch.setattr(sys, "argv", argv[1:])
            try:
                runpy.run_path(argv[1], run_name="__main__")
                code = 0
            except SystemExit as e:
                code = int(e.code or 0)
        out = capsys.readouterr().out
        assert code == 0, f"{command}\n{out[-3000:]}"
        if argv[:2] == ["rtcpy", "run"]:
            first = judge_run(ran, Path(argv[2]).name)
            if Path(argv[2]).name == "legacy_files.yaml":  # every component a legacy file (threads, worker pump)
                assert openrtm_cli(argv[1:]) == 0, capsys.readouterr().out[-3000:]
                assert judge_run(ran, "legacy_files.yaml, again").events == first.events  # where it stopped too
        if "compare.py" in command:
            same = [line for line in out.splitlines() if line.endswith("identical")]
            assert len(same) == 8, out  # Urg_to_Obstacles 1, ObstacleMonitor 5, CollisionDetection 1, Avoidance 1
            assert all(int(line.split()[2]) > 0 for line in same), out
