"""The command line as a user meets it (issue 9 §5): clear refusals, no tracebacks, fast control verbs."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import ClassVar

import pytest

from rtcpy import ConfigModel, DataFlowComponent, InPort, OutPort, param
from rtcpy._front import client
from rtcpy.cli import _parser, _values_positional, main
from rtcpy_idl import RTC

from . import zygote
from .conftest import ROOT

EXAMPLE = ROOT / "systems" / "examples" / "pipeline.yaml"
HEAVY = ("numpy", "pydantic", "yaml", "rich", "matplotlib", "rtcpy._core.component", "rtcpy._system.build")


def rtcpy(*args: str, cwd: Path | None = None, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        zygote.command(*args),  # the heavy verbs forked from the test zygote, the client verbs cold (tests/zygote.py)
        capture_output=True,
        text=True,
        timeout=60,
        cwd=cwd,
        env=env or dict(os.environ),
    )


def refused(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """argparse's refusal (exit code 2) and its message."""
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    return capsys.readouterr().err


class Described(DataFlowComponent):
    """A component with every kind of parameter description, for `rtcpy describe`."""

    inp = InPort(RTC.TimedDouble)
    out = OutPort(RTC.TimedLongSeq)
    events: ClassVar[dict[str, str]] = {"done": "the work is done", "broke": "fatal: it broke"}

    class Config(ConfigModel):
        speed: float = param(0.5, gt=0, le=2, unit="m/s", description="cruise speed of the robot")
        samples: int = param(20, ge=2, le=200, description="speeds tried per cycle")

    def on_execute(self, ec_id: int) -> None:
        self.emit("done")


# -- options and values -----------------------------------------------------------------------------------
def test_a_log_level_that_does_not_exist_is_refused_with_the_choices(capsys) -> None:
    err = refused(["run", str(EXAMPLE), "--log-level", "verbose"], capsys)
    assert "'verbose' is not a log level; choose DEBUG, INFO, WARNING, ERROR, CRITICAL" in err
    assert _parser().parse_args(["run", "f", "--log-level", "debug"]).log_level == "DEBUG"


def test_version(capsys) -> None:
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and re.match(r"rtcpy \d+\.\d+", capsys.readouterr().out)


@pytest.mark.parametrize("n", ["0", "-1", "x", "1.5"])
def test_print_n_must_be_a_positive_whole_number(capsys, n) -> None:
    assert "expected a whole number ≥ 1" in refused(["print", "A0.out", "-n", n], capsys)


@pytest.mark.parametrize("value", ["-1", "0", "inf", "nan", "soon"])
def test_run_duration_must_be_positive_seconds(capsys, value) -> None:
    assert "argument --duration: expected seconds" in refused(["run", str(EXAMPLE), "--duration", value], capsys)


@pytest.mark.parametrize(
    ("argv", "values"),
    [
        (["conf", "LRF0", "set", "start_deg", "-1e9"], ["start_deg", "-1e9"]),
        (["conf", "LRF0", "set", "start_deg", "-inf", "--json"], ["start_deg", "-inf"]),
        (["conf", "--system", "s", "LRF0", "set", "name", "-x"], ["name", "-x"]),
        (["conf", "LRF0", "set", "--set-name", "mode1", "start_deg", "-90"], ["start_deg", "-90"]),
        (["conf", "LRF0", "set", "gain", "2"], ["gain", "2"]),
    ],
)
def test_a_conf_value_may_start_with_a_minus(argv, values) -> None:
    args = _parser().parse_args(_values_positional(argv))
    assert args.instance == "LRF0" and args.action == "set" and args.args == values
    assert args.json == ("--json" in argv) and args.set_name == ("mode1" if "--set-name" in argv else None)


def test_call_arguments_may_start_with_a_minus() -> None:
    args = _parser().parse_args(_values_positional(["call", "X0.Svc", "move", "-1.5", "-2", "--system", "s"]))
    assert (args.port, args.method, args.args, args.system) == ("X0.Svc", "move", ["-1.5", "-2"], "s")


# -- files: one location per message -------------------------------------------------------------------------
def test_set_errors_say_set_once(tmp_path) -> None:
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(tmp_path / "ctl"))
    r = rtcpy("run", str(EXAMPLE), "--set", "Scaler0.nope=1", "--headless", env=env)
    assert r.returncode == 2 and r.stderr.count("--set:") == 1, r.stderr
    assert "Scaler0 has no configuration parameter 'nope'; known: gain, fail_above" in r.stderr


def test_check_says_file_line_once(tmp_path, capsys) -> None:
    f = tmp_path / "p.yaml"
    f.write_text(EXAMPLE.read_text().replace("value: 1.0", "nope: 1"))
    (tmp_path / "scaler.conf").write_text((EXAMPLE.parent / "scaler.conf").read_text())
    assert main(["check", str(f)]) == 2
    err = capsys.readouterr().err
    assert err.count(f"{f}:8:") == 1 and "Source0 has no configuration parameter 'nope'" in err, err


@pytest.mark.parametrize(
    ("name", "message"),
    [("a" * 65, "at most 64 characters"), ("..", "should match pattern"), (".hidden", "should match pattern")],
)
def test_a_system_name_that_cannot_name_a_socket_is_refused_at_check(tmp_path, capsys, name, message) -> None:
    f = tmp_path / "n.yaml"
    f.write_text(f"name: '{name}'\ncomponents:\n  S0: {{type: ConstantSource}}\n")
    assert main(["check", str(f)]) == 2
    err = capsys.readouterr().err
    assert f"{f}:1: name: " in err and message in err and "Traceback" not in err


def test_check_names_a_socket_path_too_long_for_this_control_directory(tmp_path, monkeypatch, capsys) -> None:
    f = tmp_path / "n.yaml"
    f.write_text(f"name: {'s' * 64}\ncomponents:\n  S0: {{type: ConstantSource}}\n")
    monkeypatch.setenv("RTCPY_CONTROL_DIR", "/tmp/" + "d" * 40)
    assert main(["check", str(f)]) == 2
    assert "longer than a Unix socket allows (107); set RTCPY_CONTROL_DIR" in capsys.readouterr().err
    monkeypatch.setenv("RTCPY_CONTROL_DIR", "/tmp/c")
    assert main(["check", str(f)]) == 0


def test_run_with_a_socket_path_too_long_is_a_clear_error(tmp_path) -> None:
    f = tmp_path / "n.yaml"
    f.write_text(f"name: {'s' * 64}\ncomponents:\n  S0: {{type: ConstantSource}}\n")
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(tmp_path / ("d" * 50)))
    r = rtcpy("run", str(f), "--headless", "--duration", "1", env=env)
    assert r.returncode == 1 and "longer than a Unix socket allows" in r.stderr and "Traceback" not in r.stderr


MYMOD = '''
from helper import factor
from rtcpy_components.examples import Scaler as _Scaler


class Scaler(_Scaler):
    """A scaler of the user's, next to the system file."""

    factor = factor
'''


def test_a_module_next_to_the_system_file_is_found_with_its_siblings(tmp_path) -> None:
    sysdir, elsewhere = tmp_path / "sys", tmp_path / "elsewhere"
    sysdir.mkdir()
    elsewhere.mkdir()
    (sysdir / "mymod.py").write_text(MYMOD)
    (sysdir / "helper.py").write_text("factor = 3\n")
    f = sysdir / "mine.yaml"
    f.write_text("name: mine\ncomponents:\n  S0: {type: 'mymod:Scaler'}\n")
    r = rtcpy("check", str(f), cwd=elsewhere)  # neither PYTHONPATH nor the working directory helps
    assert r.returncode == 0 and "ok: system 'mine', 1 components" in r.stdout, r.stderr
    f.write_text("name: mine\ncomponents:\n  S0: {type: 'nomod:Scaler'}\n")
    r = rtcpy("check", str(f), cwd=elsewhere)
    assert r.returncode == 2
    assert f"No module named 'nomod' for type 'nomod:Scaler': looked in {sysdir}, {elsewhere}, and the installed" in (
        r.stderr
    )
    f.write_text("name: mine\ncomponents:\n  S0: {type: 'mymod:Scalar'}\n")
    r = rtcpy("check", str(f), cwd=elsewhere)
    assert r.returncode == 2 and f"mymod ({sysdir / 'mymod.py'}) has no 'Scalar'" in r.stderr


# -- describing types ------------------------------------------------------------------------------------------
def test_describe_a_type_shows_ports_parameters_bounds_units_and_events(capsys) -> None:
    assert main(["describe", "tests.test_cli:Described"]) == 0
    out = capsys.readouterr().out
    assert "Described  (tests.test_cli:Described)" in out
    assert re.search(r"in +inp +RTC::TimedDouble", out) and re.search(r"out +out +RTC::TimedLongSeq", out)
    assert "speed: double, default 0.5, unit m/s, bounds 0<x<=2" in out and "cruise speed of the robot" in out
    assert "samples: int, default 20, bounds 2<=x<=200" in out
    assert "done: the work is done" in out


def test_describe_json_and_unknown_types(capsys) -> None:
    import json

    assert main(["describe", "Scaler", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert [p["name"] for p in d["ports"]] == ["inp", "out"] and d["parameters"][0]["name"] == "gain"
    assert main(["describe", "Scalar"]) == 2
    assert "unknown component type 'Scalar'; known: " in capsys.readouterr().err


def test_types_lists_the_entry_points(capsys) -> None:
    assert main(["types"]) == 0
    out = capsys.readouterr().out
    for name in ("LRFCapture_URG", "ObstacleAvoidance", "Scaler", "Simulator"):
        assert re.search(rf"^{name} +rtcpy_components\.", out, re.M), out


def test_help_documents_the_report_and_the_counters(capsys) -> None:
    for verb, words in (
        ("run", ["report.json", "sim_time_s", "[s]", "stopped_by", "missed_deadlines"]),
        ("cat", ["written = delivered + skipped", "overwritten", "jitter", "ms"]),
    ):
        with pytest.raises(SystemExit):
            main([verb, "--help"])
        out = capsys.readouterr().out
        assert all(w in out for w in words), (verb, out)


# -- --until ---------------------------------------------------------------------------------------------------
DECLARED = """\
name: ev
components:
  Ev0: {type: 'tests.test_cli:Described'}
"""


def test_until_an_event_no_component_declares_is_refused(tmp_path) -> None:
    f = tmp_path / "ev.yaml"
    f.write_text(DECLARED)
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(tmp_path / "ctl"))
    r = rtcpy("run", str(f), "--clock", "virtual", "--until", "nonsense", "--headless", env=env)
    assert r.returncode == 2 and "no component of ev emits 'nonsense'; events: broke (Ev0), done (Ev0)" in r.stderr
    r = rtcpy("run", str(f), "--clock", "virtual", "--until", "done", "--duration", "5", "--headless", env=env)
    assert r.returncode == 0 and "--until done; known events: broke (Ev0), done (Ev0)" in r.stderr
    assert "stopped (Ev0: done)" in r.stderr


def test_until_with_undeclared_components_warns_with_the_known_events(tmp_path) -> None:
    f = tmp_path / "ev.yaml"
    f.write_text(DECLARED + "  Src0: {type: ConstantSource}\n")
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(tmp_path / "ctl"))
    r = rtcpy("run", str(f), "--clock", "virtual", "--until", "goal", "--duration", "1", "--headless", env=env)
    assert r.returncode == 0, r.stderr
    assert "--until goal: no component declares this event; known events: broke (Ev0), done (Ev0); Src0" in r.stderr


# -- the client imports nothing heavy ------------------------------------------------------------------------
@pytest.mark.parametrize("verb", ["ls", "cat", "conf", "call", "print", "act", "con"])
def test_control_verbs_import_only_the_standard_library(verb) -> None:
    """A control verb needs a socket and JSON (issue 13: ≤ 150 ms a verb): `-X importtime` lists every
    module the verb's process imported."""
    r = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "rtcpy", verb, "--help"], capture_output=True, text=True
    )
    assert r.returncode == 0
    imported = {line.split("|")[-1].strip() for line in r.stderr.splitlines() if line.startswith("import time:")}
    assert "rtcpy.cli" in imported and "rtcpy._front.client" in imported
    heavy = sorted(m for m in imported if any(m == h or m.startswith(h + ".") for h in HEAVY))
    assert heavy == [], heavy


def test_the_client_modules_import_only_the_standard_library() -> None:
    code = "import sys, rtcpy.cli, rtcpy._front.client; print('\\n'.join(sys.modules))"
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    ours = sorted(m for m in loaded if m.startswith("rtcpy"))
    assert ours == ["rtcpy", "rtcpy._core", "rtcpy._core.paths", "rtcpy._front", "rtcpy._front.client", "rtcpy.cli"]
    assert not [m for m in loaded if m.split(".")[0] in {h.split(".")[0] for h in HEAVY[:5]}]


SAFE_LOOP = '''
from rtcpy import DataFlowComponent


class Guard(DataFlowComponent):
    """A control loop that is unsafe below 10 Hz."""

    min_rate = 10.0
'''


def ls_answers(sock: Path) -> bool:
    """Whether the system on `sock` answers the request `rtcpy ls` makes."""
    try:
        client.request(sock, {"verb": "ls"})
    except (client.ControlError, OSError):
        return False
    return True


def test_rate_below_a_components_min_rate_is_refused_at_check_and_by_rtcpy_rate(tmp_path) -> None:
    """`rtcpy rate main 0.001` was accepted: a control loop once every 1000 s. Now refused, naming the component
    and the bound, at check and against a running system, and the rate is kept."""
    (tmp_path / "guard.py").write_text(SAFE_LOOP)
    f = tmp_path / "guarded.yaml"
    f.write_text(
        "name: guarded\ncontexts:\n  main: {type: periodic, rate: 5}\ncomponents:\n  G0: {type: 'guard:Guard'}\n"
    )
    r = rtcpy("check", str(f))
    assert r.returncode == 2 and f"{f}:3: context main: rate 5 Hz is below 10 Hz" in r.stderr, r.stderr
    assert "G0 (Guard) is safe at" in r.stderr
    f.write_text(f.read_text().replace("rate: 5", "rate: 20"))
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(tmp_path / "ctl"))
    proc = subprocess.Popen(
        zygote.command("run", str(f), "--headless"),
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        for _ in range(200):  # until the system answers `ls` (asked from this process: no interpreter per poll)
            if ls_answers(tmp_path / "ctl" / "guarded.sock"):
                break
            assert proc.poll() is None, proc.communicate()[1]
            subprocess.run(["sleep", "0.05"], check=True)
        slow = rtcpy("rate", "main", "0.001", env=env)
        assert slow.returncode != 0 and "below 10 Hz, the slowest rate G0 (Guard) is safe at" in slow.stderr, slow
        kept = json.loads(rtcpy("cat", "G0", "--json", env=env).stdout)["execution_context"]["rate"]
        ok = rtcpy("rate", "main", "12", env=env)
        assert kept == 20 and ok.returncode == 0 and "main: 12 Hz" in ok.stdout, ok.stderr
    finally:
        rtcpy("exit", env=env)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


# -- help width, help before the verb, the one rule of a CORBA path ---------------------------------------------
@pytest.mark.parametrize("columns", ["0", "-5", "abc", ""])
def test_a_width_of_zero_or_less_is_no_width(columns, tmp_path) -> None:
    """`COLUMNS=0 rtcpy ls --help` took 0 for the width (argparse's width −2: 21 lines, a word a line); a value
    that is no width leaves the terminal's, and without one (stdout a pipe here) 80, as `shutil` does."""
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(tmp_path))
    at_80 = rtcpy("ls", "--help", env={**env, "COLUMNS": "80"})
    got = rtcpy("ls", "--help", env={**env, "COLUMNS": columns})
    assert got.returncode == at_80.returncode == 0 and got.stdout == at_80.stdout, got.stdout
    assert len(got.stdout.splitlines()) < 12


@pytest.mark.parametrize(("columns", "terminal", "width"), [("0", 120, 120), ("-5", 0, 80), ("30", 120, 30)])
def test_the_width_is_columns_else_the_terminal_else_80(monkeypatch, columns, terminal, width) -> None:
    from rtcpy import cli

    monkeypatch.setenv("COLUMNS", columns)
    monkeypatch.setattr(cli.os, "get_terminal_size", lambda fd: os.terminal_size((terminal, 24)))
    assert cli._columns() == width


@pytest.mark.parametrize("first", [["-h"], ["--help"], ["--he"]])
def test_help_before_a_verb_is_the_whole_help(first, capsys) -> None:
    """`rtcpy -h ls` built the control verbs' light parser and printed a top-level help without nameserver,
    import, export and cryo; the help is now that of `rtcpy --help`."""
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    whole = capsys.readouterr().out
    with pytest.raises(SystemExit) as e:
        main([*first, "ls"])
    out = capsys.readouterr().out
    assert e.value.code == 0 and out == whole
    assert all(re.search(rf"^ +{v}\b", out, re.M) for v in ("nameserver", "import", "export", "cryo", "ls")), out


def test_call_routes_a_target_by_the_one_rule_of_a_corba_path(monkeypatch) -> None:
    """cli.py tested `startswith("/")` itself before asking rtcpy.corba.call's `is_corba_path`, whose body was that
    test: two copies of one rule. Now both use rtcpy._front.targets' (a rule changed there changes the route)."""
    from rtcpy import cli
    from rtcpy._front import targets

    corba_call = pytest.importorskip("rtcpy.corba.call")
    assert corba_call.is_corba_path is targets.is_corba_path
    routed: list[str] = []
    monkeypatch.setattr(cli, "_call_corba", lambda args: routed.append(args.port) or 0)
    monkeypatch.setattr(targets, "is_corba_path", lambda target: target == "X0.P")
    assert main(["call", "X0.P", "op", "1"]) == 0 and routed == ["X0.P"]


def test_a_run_freezes_its_start_up_objects_out_of_the_collector(tmp_path: Path) -> None:
    """Gen-2 collections over a large system's start-up objects stalled its loop 50–56 ms (900 instances
    recorded: 1–4 overruns in 200 cycles): `rtcpy run` freezes them once the system has started."""
    code = (
        "import gc, sys; from rtcpy import cli; "
        "rc = cli.main(['run', sys.argv[1], '--clock', 'virtual', '--duration', '0.2', '--headless']); "
        "print(rc, gc.get_freeze_count())"
    )
    env = {**os.environ, "RTCPY_CONTROL_DIR": str(tmp_path)}
    out = subprocess.run(
        [sys.executable, "-c", code, str(ROOT / "systems" / "examples" / "pipeline.yaml")],
        capture_output=True, text=True, timeout=120, env=env, check=True,
    ).stdout.split()
    assert out[-2] == "0" and int(out[-1]) > 1000, out


def test_a_failure_before_the_stop_still_deactivates_every_instance(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """BW8: with no file descriptor left, the stop's figures raised (numpy's lazy import got EMFILE) before
    `deactivate_all`, so on_deactivated (the motors' stop) never ran and the run ended in a traceback. Whatever
    fails before it, the instances are deactivated, the rest closes, and the run says so and exits 1."""
    from rtcpy._core import context as context_mod
    from rtcpy._front import runner

    deactivated: list[int] = []
    real = runner.deactivate_all

    async def counting(system: object) -> None:
        deactivated.append(1)
        await real(system)  # type: ignore[arg-type]

    def no_fd(self: object) -> dict[str, float]:
        raise OSError(24, "Too many open files")

    monkeypatch.setattr(runner, "deactivate_all", counting)
    monkeypatch.setattr(context_mod.ContextStats, "as_dict", no_fd)
    monkeypatch.setenv("RTCPY_CONTROL_DIR", str(tmp_path))
    rc = main(["run", str(ROOT / "systems" / "avoid.yaml"), "--clock", "virtual", "--duration", "0.2", "--headless"])
    assert rc == 1 and deactivated == [1]
    said = capsys.readouterr().err
    assert "the instances are deactivated all the same" in said and "the stop failed" in said


def test_a_failed_stop_figure_still_cancels_the_play_task_before_deactivation(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """RL8: the figures and the cancelling of the status and play tasks shared one `try`, so a failed figure
    left `rtcpy play` writing recorded data into the ports while the instances were deactivated."""
    import asyncio

    from rtcpy._core import context as context_mod
    from rtcpy._front import runner

    monkeypatch.setenv("RTCPY_CONTROL_DIR", str(tmp_path))
    rec = tmp_path / "avoid.mcap"
    avoid = str(ROOT / "systems" / "avoid.yaml")
    assert main(["run", avoid, "--clock", "virtual", "--duration", "3", "--headless", "--record", str(rec)]) == 0
    alive_at_deactivation: list[bool] = []
    real = runner.deactivate_all

    async def watching(system: object) -> None:
        alive_at_deactivation.append(any(t.get_name() == "play" and not t.done() for t in asyncio.all_tasks()))
        await real(system)  # type: ignore[arg-type]

    def no_fd(self: object) -> dict[str, float]:
        raise OSError(24, "Too many open files")

    monkeypatch.setattr(runner, "deactivate_all", watching)
    monkeypatch.setattr(context_mod.ContextStats, "as_dict", no_fd)
    assert main(["play", str(rec), "--into", avoid, "--clock", "virtual", "--duration", "0.5"]) == 1
    assert alive_at_deactivation == [False]
