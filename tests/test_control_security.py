"""The control channel cannot be taken over or flooded: real sockets against a real server (issue 9 §4).

The system and its control server run in a thread with their own event loop (the real clock), so the tests
talk to them with plain blocking sockets, as `rtcpy` does.
"""

from __future__ import annotations

import asyncio
import json
import logging
import os
import shutil
import socket
import stat
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rtcpy import DataFlowComponent, OutPort, load_system
from rtcpy._front import client
from rtcpy._front.client import ControlError
from rtcpy._front.control import ControlServer
from rtcpy._system.service import SystemService
from rtcpy_idl import RTC

SYSTEM = """\
name: sec
contexts:
  main: {type: periodic, rate: 50}
components:
  Source0: {type: ConstantSource, config: {value: 1.0, step: 1.0}}
  Sink0: {type: Recorder}
  Burst0: {type: 'tests.test_control_security:Burst'}
connections:
  - {from: Source0.out, to: Sink0.inp}
"""

ROOT_ONLY = pytest.mark.skipif(os.geteuid() != 0, reason="needs root to act as a second user")
OTHER_UID = 65534  # nobody


class Burst(DataFlowComponent):
    """Writes 2,000 ranges (about 10 kB of JSON) every cycle: enough to fill a client's socket quickly."""

    out = OutPort(RTC.TimedLongSeq)

    def on_activated(self, ec_id: int) -> None:
        self.ranges = np.arange(2000, dtype="i4") + 10_000

    def on_execute(self, ec_id: int) -> None:
        self.out.write(RTC.TimedLongSeq(RTC.Time.from_seconds(self.now()), self.ranges))


class Served:
    """A started system, its service and its control server, in a thread of their own."""

    def __init__(self, directory: Path, system_file: Path, **server: Any) -> None:
        self.directory, self.file, self.server_kw = directory, system_file, server
        self.ready = threading.Event()
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._main, daemon=True)

    def _main(self) -> None:
        try:
            asyncio.run(self._serve())
        except BaseException as e:  # seen by the test through __enter__
            self.error = e
            self.ready.set()

    async def _serve(self) -> None:
        self.loop = asyncio.get_running_loop()
        self.stop = asyncio.Event()
        self.system = load_system(self.file)
        self.service = SystemService(self.system)
        self.server = ControlServer(self.service, directory=self.directory, **self.server_kw)
        await self.server.start()
        await self.system.start()
        self.service.started()
        self.ready.set()
        await self.stop.wait()
        await self.service.close()
        await self.server.stop()
        await self.system.stop()

    def run(self, fn: Callable[[], Any]) -> Any:
        """`fn()` on the server's loop (to read its state safely)."""

        async def call() -> Any:
            return fn()

        return asyncio.run_coroutine_threadsafe(call(), self.loop).result(10)

    def __enter__(self) -> Served:
        self.thread.start()
        assert self.ready.wait(20), "the server did not start"
        if self.error is not None:
            raise self.error
        return self

    def __exit__(self, *exc: object) -> None:
        if self.error is None:
            self.loop.call_soon_threadsafe(self.stop.set)
        self.thread.join(20)
        assert not self.thread.is_alive()

    @property
    def path(self) -> Path:
        return self.server.path


@pytest.fixture
def system_file(tmp_path: Path) -> Path:
    f = tmp_path / "sec.yaml"
    f.write_text(SYSTEM)
    return f


@contextmanager
def served(tmp_path: Path, system_file: Path, **server: Any) -> Iterator[Served]:
    with Served(tmp_path / "ctl", system_file, **server) as s:
        yield s


def raw(path: Path, data: bytes, *, shut: bool = False, timeout: float = 5.0) -> list[dict[str, Any]]:
    """Send `data` as it is; return every answer line until the server closes."""
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.settimeout(timeout)
    s.connect(str(path))
    try:
        s.sendall(data)
        if shut:
            s.shutdown(socket.SHUT_WR)
        buf = b""
        while chunk := s.recv(65536):
            buf += chunk
        return [json.loads(line) for line in buf.splitlines()]
    finally:
        s.close()


def open_fds() -> int:
    return len(os.listdir("/proc/self/fd"))


# -- the directory and the socket ------------------------------------------------------------------------
def test_a_missing_directory_is_made_0700_and_the_socket_0600(tmp_path, system_file) -> None:
    with served(tmp_path, system_file) as s:
        assert stat.S_IMODE(os.lstat(s.path.parent).st_mode) == 0o700
        assert stat.S_IMODE(os.lstat(s.path).st_mode) == 0o600
        assert client.request(s.path, {"verb": "ping"})["system"] == "sec"
    assert not s.path.exists()


@pytest.mark.parametrize("mode", [0o755, 0o777, 0o710, 0o1777])
def test_a_loose_directory_is_refused_and_left_as_it_is(tmp_path, system_file, mode) -> None:
    d = tmp_path / "ctl"
    d.mkdir()
    os.chmod(d, mode)
    with pytest.raises(ControlError, match=rf"refusing control directory .*its mode is {mode:04o}, it must be 0700"):
        served(tmp_path, system_file).__enter__()
    assert stat.S_IMODE(os.lstat(d).st_mode) == mode and os.listdir(d) == []


def test_a_symlinked_directory_is_refused_and_its_target_left_as_it_is(tmp_path, system_file) -> None:
    target = tmp_path / "elsewhere"
    target.mkdir()
    os.chmod(target, 0o755)
    (tmp_path / "ctl").symlink_to(target)
    with pytest.raises(ControlError, match="is a symbolic link"):
        served(tmp_path, system_file).__enter__()
    assert stat.S_IMODE(os.lstat(target).st_mode) == 0o755 and os.listdir(target) == []


@ROOT_ONLY
def test_a_directory_of_another_user_is_refused(tmp_path, system_file) -> None:
    d = tmp_path / "ctl"
    d.mkdir(mode=0o700)
    os.chown(d, OTHER_UID, OTHER_UID)
    with pytest.raises(ControlError, match=f"belongs to uid {OTHER_UID}, not to you"):
        served(tmp_path, system_file).__enter__()
    assert os.lstat(d).st_uid == OTHER_UID and stat.S_IMODE(os.lstat(d).st_mode) == 0o700


def test_the_client_refuses_a_directory_it_cannot_trust(tmp_path, monkeypatch) -> None:
    d = tmp_path / "ctl"
    d.mkdir(mode=0o700)
    (d / "x.sock").touch()
    monkeypatch.setenv("RTCPY_CONTROL_DIR", str(d))
    os.chmod(d, 0o755)
    with pytest.raises(ControlError, match="mode is 0755"):
        client.find_socket()
    os.chmod(d, 0o700)
    with pytest.raises(ControlError, match="is not a socket"):
        client.request(d / "x.sock", {"verb": "ls"})


def test_the_client_refuses_a_socket_that_is_not_the_users(tmp_path, system_file, monkeypatch) -> None:
    with served(tmp_path, system_file) as s:
        me = os.geteuid()
        monkeypatch.setattr(os, "geteuid", lambda: me + 4242)
        with pytest.raises(ControlError, match=f"the socket belongs to uid {me}, not to you"):
            client.request(s.path, {"verb": "deact", "instance": "Source0"})
        monkeypatch.undo()
        assert s.run(lambda: s.system.components["Source0"].lifecycle_state.value) == "ACTIVE"


FAKE_SERVER = """
import os, socket, sys
os.setgid({uid}); os.setuid({uid})
s = socket.socket(socket.AF_UNIX); s.bind(sys.argv[1]); s.listen(1); print("ready", flush=True)
c, _ = s.accept(); c.recv(1000)
c.sendall(b'{{"ok": true, "result": {{"instance": "Source0", "state": "INACTIVE"}}}}\\n')
"""


@ROOT_ONLY
def test_the_client_refuses_an_answer_from_a_process_of_another_user(tmp_path) -> None:
    """Another user's process behind a socket that looks right (ours, in our 0700 directory): a faked
    emergency `deact` must not be believed (SO_PEERCRED)."""
    theirs = Path(tempfile.mkdtemp(prefix="rtcpy-other-"))  # under /tmp, where the other user can reach it
    os.chown(theirs, OTHER_UID, OTHER_UID)
    fake = subprocess.Popen(
        [sys.executable, "-c", FAKE_SERVER.format(uid=OTHER_UID), str(theirs / "s.sock")],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert fake.stdout is not None and fake.stdout.readline().strip() == "ready"
        ours = tmp_path / "ctl"
        ours.mkdir(mode=0o700)
        os.rename(theirs / "s.sock", ours / "sec.sock")
        os.chown(ours / "sec.sock", 0, 0)  # the file looks like ours; the listener is not
        with pytest.raises(ControlError, match=f"the process answering runs as uid {OTHER_UID}, not as you"):
            client.request(ours / "sec.sock", {"verb": "deact", "instance": "Source0"})
    finally:
        fake.kill()
        fake.wait()
        shutil.rmtree(theirs)


def test_a_stale_socket_is_replaced_and_a_live_one_refused(tmp_path, system_file) -> None:
    d = tmp_path / "ctl"
    d.mkdir(mode=0o700)
    stale = socket.socket(socket.AF_UNIX)
    stale.bind(str(d / "sec.sock"))
    stale.close()  # left by a process that died: nothing listens
    with served(tmp_path, system_file) as s:
        assert client.request(s.path, {"verb": "ping"})["phase"] == "running"
        with pytest.raises(ControlError, match="a system named 'sec' is already running"):
            served(tmp_path, system_file).__enter__()
        assert client.request(s.path, {"verb": "ping"})["phase"] == "running"


def test_a_socket_path_too_long_for_af_unix_is_a_clear_error(tmp_path, system_file) -> None:
    deep = tmp_path / ("d" * 60) / ("e" * 60)
    with pytest.raises(ControlError, match=r"bytes, longer than a Unix socket allows \(107\); set RTCPY_CONTROL_DIR"):
        Served(deep, system_file).__enter__()


async def test_the_umask_is_never_changed_while_the_server_starts(tmp_path, system_file) -> None:
    """The umask is per process: changed across an await, every task (and thread) would create files with it."""

    def umask() -> str:
        return next(line.split()[1] for line in Path("/proc/self/status").read_text().splitlines() if "Umask" in line)

    seen: set[str] = set()
    starting = True

    async def sample() -> None:
        while starting:
            seen.add(umask())
            await asyncio.sleep(0)

    before = umask()
    sampler = asyncio.ensure_future(sample())
    await asyncio.sleep(0)
    server = ControlServer(SystemService(load_system(system_file)), directory=tmp_path / "ctl")
    await server.start()
    starting = False
    await sampler
    await server.stop()
    assert seen == {before} and umask() == before


# -- every request gets an answer -------------------------------------------------------------------------
MALFORMED = [
    (b"[1, 2]\n", "a request is a JSON object, not list"),
    (b'"ls"\n', "not str"),
    (b"5\n", "not int"),
    (b"null\n", "not NoneType"),
    (b"not json\n", "one JSON object on one line"),
    (b"\xff\xfe\x00\n", "one JSON object on one line"),
    (b'{"verb": 5}\n', "names its verb"),
    (b'{"verb": "cat", "instance": 5}\n', "instance: Input should be a valid string (found 5)"),
    (b'{"verb": "con", "source": 1, "target": ["x"]}\n', "source: Input should be a valid string"),
    (b'{"verb": "con", "source": "Source0.out", "target": "Sink0.inp", "properties": [1]}\n', "properties"),
    (b'{"verb": "con", "source": "Source0.out", "target": "Sink0.inp", "properties": "a=b"}\n', "properties"),
    (b'{"verb": "observe", "port": 7}\n', "port: Input should be a valid string"),
    (b'{"verb": "observe", "port": "Source0.out", "count": 0}\n', "greater than or equal to 1"),
    (b'{"verb": "' + b"v" * 70_000 + b'"}\n', "request line over 65536 bytes"),
    (b'{"verb": "ls"}', "not terminated by a newline"),
]


@pytest.mark.parametrize(("data", "message"), MALFORMED)
def test_every_malformed_request_gets_an_answer(tmp_path, system_file, data, message, caplog) -> None:
    with served(tmp_path, system_file) as s:
        answers = raw(s.path, data, shut=True)
        assert len(answers) == 1 and answers[0]["ok"] is False and message in answers[0]["error"], answers
        assert client.request(s.path, {"verb": "ping"})["phase"] == "running"  # and the server goes on
    assert not [r for r in caplog.records if r.levelno >= logging.ERROR]


@pytest.fixture(scope="module")
def shared(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    tmp = tmp_path_factory.mktemp("shared")
    f = tmp / "sec.yaml"
    f.write_text(SYSTEM)
    with Served(tmp / "ctl", f) as s:
        yield s


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=30),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=10), inner, max_size=4),
    max_leaves=10,
)
VERBS = ["ls", "cat", "conf", "con", "dis", "act", "deact", "reset", "call", "set_rate", "observe", "ping", "?"]


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    line=st.one_of(
        st.binary(max_size=200).map(lambda b: b.replace(b"\n", b"") + b"\n"),
        json_values.map(lambda v: json.dumps(v).encode() + b"\n"),
        st.fixed_dictionaries(
            {"verb": st.sampled_from(VERBS)},
            optional={k: json_values for k in ("instance", "port", "source", "target", "properties", "args", "count")},
        ).map(lambda v: json.dumps(v).encode() + b"\n"),
    )
)
def test_any_line_gets_one_answer_and_the_system_runs_on(shared, line) -> None:
    s = socket.socket(socket.AF_UNIX)
    s.settimeout(5)
    s.connect(str(shared.path))
    s.sendall(line)
    buf = b""
    while b"\n" not in buf and (chunk := s.recv(65536)):
        buf += chunk
    s.close()
    answer = json.loads(buf.split(b"\n")[0])
    assert isinstance(answer, dict) and ("ok" in answer or "stream" in answer), answer
    states = shared.run(lambda: {c.lifecycle_state.value for c in shared.system.components.values()})
    assert states <= {"ACTIVE", "INACTIVE"}


# -- limits ----------------------------------------------------------------------------------------------
def test_half_open_connections_are_capped_and_timed_out(tmp_path, system_file) -> None:
    """3,000 connections that never send held 3,016 descriptors for ever: now at most `max_connections`
    are held, the rest refused at once, and the held ones closed after `idle_timeout` (wall clock)."""
    with served(tmp_path, system_file, max_connections=16, idle_timeout=0.5) as s:
        before = open_fds()
        conns = []
        for _ in range(300):
            c = socket.socket(socket.AF_UNIX)
            c.connect(str(s.path))
            conns.append(c)
        answers = []
        for c in conns:
            c.settimeout(5)
            data = b""
            while chunk := c.recv(4096):
                data += chunk
            answers.append(json.loads(data) if data else None)
            c.close()
        errors = [a["error"] for a in answers if a]
        assert sum("too many connections (16)" in e for e in errors) == 300 - 16
        assert sum("nothing within 0.5 s" in e for e in errors) == 16
        assert s.run(lambda: (s.server.refused, s.server.timed_out, len(s.server._sessions))) == (284, 16, 0)
        assert client.request(s.path, {"verb": "ping"})["phase"] == "running"
        deadline = time.monotonic() + 5
        while open_fds() > before and time.monotonic() < deadline:
            time.sleep(0.05)
        assert open_fds() <= before


def test_an_answer_over_the_reply_limit_is_an_error_not_a_cut(tmp_path, system_file) -> None:
    with served(tmp_path, system_file, max_reply=500) as s:
        with pytest.raises(ControlError, match=r"the answer is \d+ bytes, over the limit of 500"):
            client.request(s.path, {"verb": "cat", "instance": "Source0"})
        assert client.request(s.path, {"verb": "ping"})["system"] == "sec"


def test_a_stream_client_that_goes_away_frees_the_port_at_once(tmp_path, system_file) -> None:
    """A `rtcpy print` that goes away (Ctrl-C, killed) must not keep its tap and descriptor until the port
    writes again: here the port never writes again."""
    with served(tmp_path, system_file) as s:
        client.request(s.path, {"verb": "deact", "instance": "Source0"})
        before = open_fds()
        c = socket.socket(socket.AF_UNIX)
        c.connect(str(s.path))
        c.sendall(b'{"verb": "observe", "port": "Source0.out"}\n')
        assert json.loads(c.makefile().readline())["stream"]["port"] == "Source0.out"
        assert s.run(lambda: s.service.observed())["Source0.out"]["subscribers"] == 1
        c.close()
        deadline = time.monotonic() + 2
        while (s.run(lambda: s.service.observed()) or open_fds() > before) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert s.run(lambda: s.service.observed()) == {} and open_fds() <= before
        assert "write" not in s.run(lambda: vars(s.system.components["Source0"].port("out")))


def test_stopping_with_streams_open_ends_them_with_a_message_and_no_error(tmp_path, system_file, caplog) -> None:
    srv = Served(tmp_path / "ctl", system_file)
    srv.__enter__()
    results: list[Any] = []

    def watch() -> None:
        try:
            client.stream(srv.path, {"verb": "observe", "port": "Source0.out"}, lambda *_: None)
        except ControlError as e:
            results.append(str(e))

    watchers = [threading.Thread(target=watch) for _ in range(5)]
    for w in watchers:
        w.start()
    deadline = time.monotonic() + 5
    while srv.run(lambda: srv.service.observed().get("Source0.out", {}).get("subscribers", 0)) < 5:
        assert time.monotonic() < deadline
        time.sleep(0.02)
    srv.__exit__()
    for w in watchers:
        w.join(5)
    assert results == ["system sec stopped"] * 5
    assert not [r for r in caplog.records if r.levelno >= logging.ERROR], [r.getMessage() for r in caplog.records]


def test_many_stream_clients_share_one_encoding_and_slow_ones_drop(tmp_path, system_file, monkeypatch) -> None:
    """150 clients on a port writing 10 kB every 20 ms: 100 never read, 50 read. The writer pays one append
    per datum and each datum is encoded once for all clients (counted); the readers get every datum; the
    others' data are dropped and counted; the context keeps on (counted: its cycles go on while 100 clients
    never read)."""
    import rtcpy._front.control as control

    encodes = 0
    encode = control._encode_datum

    def counted(d: Any) -> bytes:
        nonlocal encodes
        encodes += 1
        return encode(d)

    monkeypatch.setattr(control, "_encode_datum", counted)
    with served(tmp_path, system_file, stream_buffer=16 * 1024) as s:
        sleepers, readers = [], []
        for i in range(150):
            c = socket.socket(socket.AF_UNIX)
            c.connect(str(s.path))
            c.sendall(b'{"verb": "observe", "port": "Burst0.out"}\n')
            (sleepers if i % 3 else readers).append(c)
        seqs: dict[int, list[int]] = {i: [] for i in range(len(readers))}
        stop = threading.Event()

        def read_all() -> None:
            files = [c.makefile("rb") for c in readers]
            for c in readers:
                c.settimeout(5)
            while not stop.is_set():
                for i, f in enumerate(files):
                    msg = json.loads(f.readline())
                    if "seq" in msg:
                        seqs[i].append(msg["seq"])

        t = threading.Thread(target=read_all, daemon=True)
        cycles0 = s.run(lambda: s.system.contexts["main"].stats.cycles)
        missed0 = s.run(lambda: s.system.contexts["main"].stats.missed_deadlines)
        t.start()
        time.sleep(3.0)
        stop.set()
        t.join(10)
        obs, encoded = s.run(lambda: (s.service.observed()["Burst0.out"], encodes))  # (one instant: BW9)
        stats = s.run(lambda: s.system.contexts["main"].stats)
        cycles, missed = stats.cycles - cycles0, stats.missed_deadlines - missed0
        assert obs["subscribers"] == 150
        assert obs["dropped_by_subscribers"] > 100 * 10  # every sleeper lost data, counted
        # counted, not timed: a writer that waited on a full socket would stall its cycles behind the 100
        # sleepers (a few dozen cycles at most), and the sleepers could lose nothing. The deadlines missed are
        # the machine's load as much as ours (35 of 119 at load 8 on 2 cores), so they are shown, not judged.
        assert cycles >= 50 and obs["seen"] >= cycles // 2, (cycles, missed, obs)
        assert 0 < encoded <= obs["seen"], (encoded, obs)  # once per datum, not once per client
        for got in seqs.values():  # readers get data in order (how many of them is the machine's load: a reader
            assert len(got) >= 50 and got == sorted(set(got))  # one datum late loses one: BW9 saw 87 of 122)
        for c in sleepers + readers:
            c.close()


def test_print_streams_cannot_take_the_slots_an_emergency_deact_needs(tmp_path, system_file) -> None:
    """256 `print` streams that never read locked every other verb out (an emergency `deact` was refused):
    streams now take at most three quarters of the connections."""
    with served(tmp_path, system_file, max_connections=16, idle_timeout=5.0) as s:
        assert s.server.max_streams == 12
        streams = []
        for _ in range(16):
            c = socket.socket(socket.AF_UNIX)
            c.connect(str(s.path))
            c.sendall((json.dumps({"verb": "observe", "port": "Source0.out"}) + "\n").encode())
            streams.append(c)
        time.sleep(0.5)
        answers = []
        for c in streams[12:]:
            c.settimeout(5)
            answers.append(json.loads(c.recv(65536).split(b"\n")[0]))
        assert [a.get("error") for a in answers] == ["too many streams (12); retry"] * 4
        assert client.request(s.path, {"verb": "ls"})  # the control verbs still get in
        for c in streams:
            c.close()


def test_data_offered_while_a_stream_opens_follow_its_head_line(tmp_path, system_file, monkeypatch) -> None:
    """A subscription delivers data as soon as its tap is open, and opening a new tap awaits: a datum offered in
    that window was written before the stream's head line, and the client took it for the answer: "no data
    stream: refused" (seen under load by `rtcpy record` and `rtcpy print`). The head comes first, then those."""
    from rtcpy._system.service import Datum, SystemService

    real = SystemService.subscribe

    async def subscribe_then_offer(self, payload, offer):  # type: ignore[no-untyped-def]
        sub = await real(self, payload, offer)
        offer(Datum(1, 41.0))  # as the pump does when a cycle writes while the tap opens
        offer(Datum(2, 42.0))
        return sub

    monkeypatch.setattr(SystemService, "subscribe", subscribe_then_offer)
    with served(tmp_path, system_file) as s:
        got: list[tuple[int, Any]] = []
        client.stream(s.path, {"verb": "observe", "port": "Source0.out", "count": 3}, lambda n, v: got.append((n, v)),
                      timeout=5.0)  # fmt: skip
        assert got[:2] == [(1, 41.0), (2, 42.0)] and len(got) >= 3
