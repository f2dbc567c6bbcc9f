"""A far InPortCdr that stops answering (its process stopped with SIGSTOP: it neither reads nor replies) never
blocks the writing loop (issue 10: the loop never waits for the network). Real processes, real bytes: the
far end is the plain omniORB sink of tests/corba/put_timing.py. The sender thread waits in its put; the
loop keeps turning between the writes, the queue fills to its bound, every write beyond it is counted
`send_failed`; once the peer runs again every queued datum is put and the counts add up."""

from __future__ import annotations

import asyncio
import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

from rtcpy._ports.connector import Connector
from rtcpy._ports.profile import ConnectorProfile
from rtcpy_idl import RTC

from ..conftest import require_corba

ROOT = Path(__file__).resolve().parents[2]
STALL_TIMEOUT_MS = 60_000  # [ms] the put's bound here: longer than the test, so the stall is only the peer's
BEYOND = 50  # writes beyond the queue's bound while the peer is stopped


async def _turns(counter: list[int], stop: asyncio.Event) -> None:
    """Count the loop's turns (one per ``sleep(0)``) until `stop`."""
    while not stop.is_set():
        counter[0] += 1
        await asyncio.sleep(0)


async def _stalled(sink: Any, peer: subprocess.Popen[str], queue_bound: int) -> dict[str, Any]:
    from rtcpy import cdr
    from rtcpy.corba import cdr_transport

    conn = Connector(ConnectorProfile.from_properties({"dataport.interface_type": "corba_cdr"}),
                     source="here.out", target="far.inp")  # fmt: skip
    sender = cdr_transport._Sender(conn, sink, True, cdr.code_set_named("ISO-8859-1"))
    turns, stop = [0], asyncio.Event()
    ticker = asyncio.create_task(_turns(turns, stop))
    os.kill(peer.pid, signal.SIGSTOP)
    try:
        sender.send(RTC.TimedLong(RTC.Time(0, 0), 0))
        while sender.queue.qsize():  # the sender thread takes it and waits in its put for a reply
            await asyncio.sleep(0.001)
        turns_between = []
        for n in range(1, queue_bound + BEYOND + 1):
            before = turns[0]
            assert sender.send(RTC.TimedLong(RTC.Time(0, 0), n))
            await asyncio.sleep(0)
            await asyncio.sleep(0)
            turns_between.append(turns[0] - before)
        stalled = {"queued": sender.queue.qsize(), "send_failed": conn.stats.send_failed, "sent": sender.sent}
    finally:
        os.kill(peer.pid, signal.SIGCONT)
    async with asyncio.timeout(30):
        while sender.sent < queue_bound + 1:
            await asyncio.sleep(0.01)
    stop.set()
    await ticker
    sender.stop()
    return {**stalled, "turns_between": turns_between, "sent_after": sender.sent, "closed": conn.closed}


def test_a_stopped_peer_never_blocks_the_loop_and_every_write_is_counted() -> None:
    require_corba()
    from rtcpy.corba import cdr_transport, orb, stubs
    from rtcpy.corba._omniorb import omniorb

    peer = subprocess.Popen(
        [sys.executable, "-m", "tests.corba.put_timing", "--serve"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, cwd=ROOT,
    )  # fmt: skip
    try:
        assert peer.stdout is not None
        ior = peer.stdout.readline().strip()
        sink = orb.orb().string_to_object(ior)._narrow(stubs.openrtm().OpenRTM.InPortCdr)
        omniorb().setClientCallTimeout(sink, STALL_TIMEOUT_MS)
        bound = cdr_transport.SEND_QUEUE
        got = asyncio.run(_stalled(sink, peer, bound))
    finally:
        if peer.stdin is not None:
            peer.stdin.close()
        os.kill(peer.pid, signal.SIGCONT)  # (a failure while it was stopped would leave it stopped for ever)
        try:
            peer.wait(10)
        except subprocess.TimeoutExpired:
            peer.kill()
            peer.wait()
    # while stopped: the first datum in the sender's put, the queue full, the rest counted, nothing put
    assert got["sent"] == 0 and got["queued"] == bound and got["send_failed"] == BEYOND
    # the loop turned between every two writes (the ticker ran each time: no write waited for the network)
    assert min(got["turns_between"]) >= 1
    # the peer running again: the datum in flight and every queued one put; written = sent + counted losses
    assert got["sent_after"] == bound + 1 and not got["closed"]
    assert got["sent_after"] + got["send_failed"] == bound + BEYOND + 1
