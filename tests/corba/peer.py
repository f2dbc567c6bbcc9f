"""An OpenRTM-style RT-Component for the tests, written with plain omniORB and the stubs rtctree-aist ships.

No rtcpy inside: it is the other side that rtcpy will be tested against, made to answer as OpenRTM-aist-Python
2.1.0 does where ``../shared/spec/openrtm-wire.md`` says how (section numbers below are that file's):

- a component ``<name>.rtc`` bound at the root of the naming service (§2.1), on ``OpenRTM__POA.DataFlowComponent``
  so its IOR carries ``IDL:openrtm.aist.go.jp/OpenRTM/DataFlowComponent:1.0`` (§1.2), its profile (§3.2), one
  periodic execution context (§9), a Configuration with sets ``default``/``mode0`` and the hidden ones (§8);
- an OutPort ``out`` writing one datum per cycle while ACTIVE (``data`` = 0, 1, 2, ...), pushing with
  ``put`` to the ``InPortCdr`` it narrows from ``dataport.corba_cdr.inport_ior`` (flush inside the cycle;
  new/periodic from a worker), or serving ``get`` from an ``OutPortCdr`` per pull connector (§5.3, §6);
- an InPort ``in`` creating one ``InPortCdr`` servant per push connector and publishing ``inport_ior`` and
  ``inport_ref``, one ring buffer shared by all its connectors (§6.4), and pulling from the ``OutPortCdr``
  of pull connectors once per cycle;
- ``connect`` / ``notify_connect`` / ``disconnect`` / ``notify_disconnect`` exactly in §5's order, with its
  return codes, the ``little,big`` endian insertion, uuid1 connector ids, the duplicate guard, the
  string-Any rebuild of the properties, and dead connectors pruned on ``get_port_profile`` (§5.6).

Run: ``python -m tests.corba.peer --name Peer0 --nameserver 127.0.0.1:2809``. The first line on stdout is
``READY <name> <IOR>``; then one JSON object per line for what the tests watch (``received``, ``connected``,
``disconnected``, ``decode_error``, ``write_failed``, ``exit``). ``exit()`` (rtexit) disconnects every port,
unbinds the name and ends the process; SIGTERM ends it *without* unbinding, as OpenRTM leaves its bindings
behind when killed (§2.1).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import sys
import threading
import time
import uuid
from collections import deque
from typing import Any

import CosNaming  # omniORBpy's naming stubs
import omniORB
from omniORB import CORBA
from rtctree.rtc import RTC, RTC__POA, OpenRTM, OpenRTM__POA, SDOPackage, SDOPackage__POA

OK = RTC.RTC_OK
DATA_TYPES = {  # OpenRTM name → (stub class, datum for the n-th cycle)
    "TimedLong": (RTC.TimedLong, lambda n: n),
    "TimedDouble": (RTC.TimedDouble, lambda n: n + 0.5),
    "TimedString": (RTC.TimedString, lambda n: f"héllo {n}"),  # é: one octet in omniORB's ISO-8859-1
}
SUBSCRIPTIONS = ("flush", "new", "periodic")


# --- property lists (SDOPackage::NVList) ---------------------------------------------------------------------


def nv(name: str, value: str) -> Any:
    return SDOPackage.NameValue(name, CORBA.Any(CORBA.TC_string, value))


def nv_value(props: list[Any], name: str) -> Any:
    for p in props:
        if p.name == name:
            return p.value.value()
    return None


def nv_text(props: list[Any], name: str) -> str | None:
    value = nv_value(props, name)
    return value if isinstance(value, str) else None


def as_string_anys(props: list[Any]) -> list[Any]:
    """OpenRTM's side effect in a data port's notify_connect (§5.2): the list rebuilt as string Anys, an objref
    Any becoming the repr text of the object."""
    return [nv(p.name, v if isinstance(v := p.value.value(), str) else str(v)) for p in props]


def set_nv(props: list[Any], name: str, value: str) -> None:
    for i, p in enumerate(props):
        if p.name == name:
            props[i] = nv(name, value)
            return
    props.append(nv(name, value))


def now() -> Any:
    t = time.time()
    return RTC.Time(int(t) & 0xFFFFFFFF, int((t % 1) * 1e9))


class Log:
    """One JSON object per line on stdout; the tests read them."""

    def __init__(self) -> None:
        self.lock = threading.Lock()

    def __call__(self, event: str, **fields: Any) -> None:
        with self.lock:
            sys.stdout.write(json.dumps({"event": event, **fields}) + "\n")
            sys.stdout.flush()


# --- connectors and ports ------------------------------------------------------------------------------------


class Connector:
    """One connection of one port: its profile, the servant it provides, the object it consumes."""

    def __init__(self, cp: Any) -> None:
        self.profile = cp
        self.id: str = cp.connector_id
        props = cp.properties
        self.dataflow = nv_text(props, "dataport.dataflow_type")
        self.subscription = nv_text(props, "dataport.subscription_type") or "flush"
        endian = (nv_text(props, "dataport.serializer.cdr.endian") or "little").split(",")[0].strip()
        self.endian = endian  # 'little', 'big', or anything else: every write then fails (§6.3)
        self.push_rate = float(nv_text(props, "dataport.publisher.push_rate") or 10.0)
        self.servant_id: Any = None  # the provided InPortCdr / OutPortCdr
        self.consumer: Any = None  # the narrowed InPortCdr / OutPortCdr of the other side
        self.pending: Any = None  # new/periodic: the newest datum not yet sent
        self.last_pulled = -1  # pull: the sequence number of the datum get() gave last
        self.lost = False
        self.wake = threading.Condition()
        self.closed = False

    @property
    def little(self) -> bool:
        return self.endian == "little"


class Port(RTC__POA.PortService):
    """PortService as OpenRTM's PortBase (§4, §5), with the data-port hooks in the subclasses."""

    port_type = ""

    def __init__(self, peer: Peer, name: str, properties: list[tuple[str, str]]) -> None:
        self.peer = peer
        self.name = name
        self.properties = [nv(k, v) for k, v in properties]
        self.connectors: dict[str, Connector] = {}
        self.lock = threading.RLock()
        self.ref = peer.poa.id_to_reference(peer.poa.activate_object(self))

    # profile

    def get_port_profile(self) -> Any:
        self.prune_dead()
        return RTC.PortProfile(
            f"{self.peer.name}.{self.name}", [], self.ref, self.profiles(), self.peer.ref, self.properties
        )

    def get_connector_profiles(self) -> list[Any]:
        self.prune_dead()
        return self.profiles()

    def get_connector_profile(self, connector_id: str) -> Any:
        with self.lock:
            c = self.connectors.get(connector_id)
        return c.profile if c else RTC.ConnectorProfile("", "", [], [])

    def profiles(self) -> list[Any]:
        with self.lock:
            return [c.profile for c in self.connectors.values()]

    def prune_dead(self) -> None:
        """§5.6: a connector with a port that is gone, or that raises, is disconnected."""
        with self.lock:
            connectors = list(self.connectors.values())
        for c in connectors:
            for p in c.profile.ports:
                if p._is_equivalent(self.ref):
                    continue
                try:
                    dead = p._non_existent()
                except CORBA.Exception:
                    dead = True
                if dead:
                    self.peer.log("dead_connection", port=self.name, connector=c.id)
                    self.disconnect(c.id)
                    break

    # connect (§5.1) and notify_connect (§5.2)

    def connect(self, cp: Any) -> tuple[Any, Any]:
        try:
            if nv_value(cp.properties, "dataport.serializer.cdr.endian") is None:
                cp.properties.append(nv("dataport.serializer.cdr.endian", "little,big"))
            if not cp.connector_id:
                cp.connector_id = str(uuid.uuid1())
            with self.lock:
                if cp.connector_id in self.connectors:
                    return RTC.PRECONDITION_NOT_MET, cp
            rc, cp = cp.ports[0].notify_connect(cp)
            if rc != OK:
                self.disconnect(cp.connector_id)
            return rc, cp
        except Exception as e:  # an empty port list, a dead first port, ...
            self.peer.log("connect_failed", port=self.name, error=repr(e))
            return RTC.BAD_PARAMETER, cp

    def notify_connect(self, cp: Any) -> tuple[Any, Any]:
        rc = self.precheck(cp)
        if rc != OK:
            return rc, cp
        conn = Connector(cp)
        results = [self.publish(cp, conn)]
        rc_next, cp = self.connect_next(cp)
        results.append(rc_next)
        conn.profile = cp
        results.append(self.subscribe(cp, conn))
        with self.lock:
            self.connectors[cp.connector_id] = conn  # stored even when a step failed, as OpenRTM does
        failed = [r for r in results if r != OK]
        if not failed:
            self.connected(conn)
        return (failed[0] if failed else OK), cp

    def connect_next(self, cp: Any) -> tuple[Any, Any]:
        ports = list(cp.ports)
        for i, p in enumerate(ports):
            if p._is_equivalent(self.ref):
                if i + 1 < len(ports):
                    return ports[i + 1].notify_connect(cp)
                return OK, cp
        return RTC.BAD_PARAMETER, cp

    def precheck(self, cp: Any) -> Any:
        if (nv_text(cp.properties, "dataport.allow_dup_connection") or "").upper() == "YES":
            return OK
        others = [p for p in cp.ports if not p._is_equivalent(self.ref)]
        with self.lock:
            for c in self.connectors.values():
                if any(o._is_equivalent(q) for o in others for q in c.profile.ports):
                    return RTC.PRECONDITION_NOT_MET
        return OK

    def publish(self, cp: Any, conn: Connector) -> Any:
        return OK

    def subscribe(self, cp: Any, conn: Connector) -> Any:
        return OK

    def connected(self, conn: Connector) -> None:
        self.peer.log("connected", port=self.name, connector=conn.id, dataflow=conn.dataflow,
                      subscription=conn.subscription, endian=conn.endian)

    def release(self, conn: Connector) -> None:
        """Drop what the connector provided and consumed."""
        conn.closed = True
        with conn.wake:
            conn.wake.notify_all()
        if conn.servant_id is not None:
            with contextlib.suppress(CORBA.Exception):
                self.peer.poa.deactivate_object(conn.servant_id)
            conn.servant_id = None
        conn.consumer = None

    # disconnect (§5.4)

    def disconnect(self, connector_id: str) -> Any:
        with self.lock:
            conn = self.connectors.get(connector_id)
        if conn is None:
            return RTC.BAD_PARAMETER
        for p in conn.profile.ports:
            try:
                return p.notify_disconnect(connector_id)
            except CORBA.Exception:
                continue  # a dead port: try the next
        self.drop(connector_id)  # nobody answered, not even this port through its reference
        return RTC.RTC_ERROR

    def notify_disconnect(self, connector_id: str) -> Any:
        with self.lock:
            conn = self.connectors.get(connector_id)
        if conn is None:
            return RTC.BAD_PARAMETER
        rc = OK
        ports = list(conn.profile.ports)
        for i, p in enumerate(ports):
            if p._is_equivalent(self.ref) and i + 1 < len(ports):
                try:
                    rc = ports[i + 1].notify_disconnect(connector_id)
                except CORBA.Exception:
                    rc = OK  # exceptions of later ports are skipped
                break
        self.drop(connector_id)
        return rc

    def drop(self, connector_id: str) -> None:
        with self.lock:
            conn = self.connectors.pop(connector_id, None)
        if conn is not None:
            self.release(conn)
            self.peer.log("disconnected", port=self.name, connector=connector_id)

    def disconnect_all(self) -> Any:
        rc = OK
        with self.lock:
            ids = list(self.connectors)
        for cid in ids:
            r = self.disconnect(cid)
            if r != OK:
                rc = r
        return rc


class DataPort(Port):
    """What OpenRTM's InPortBase/OutPortBase add to PortBase: the side's data type in the connector, the
    string-Any rebuild, the interface and dataflow checks."""

    side = ""

    def __init__(self, peer: Peer, name: str, properties: list[tuple[str, str]]) -> None:
        super().__init__(peer, name, properties)

    def precheck(self, cp: Any) -> Any:
        props = as_string_anys(list(cp.properties))
        set_nv(props, f"dataport.{self.side}.data_type", self.peer.repo_id)
        cp.properties = props
        with self.lock:
            if len(self.connectors) >= 100:  # fan_out / fan_in
                return RTC.PRECONDITION_NOT_MET
        return super().precheck(cp)

    def flow_of(self, cp: Any) -> str | None:
        """The connector's dataflow if this port can serve it (corba_cdr, push or pull); None otherwise."""
        if nv_text(cp.properties, "dataport.interface_type") != "corba_cdr":
            return None
        flow = nv_text(cp.properties, "dataport.dataflow_type")
        return flow if flow in ("push", "pull") else None


class OutPort(DataPort):
    port_type = "DataOutPort"
    side = "outport"

    def __init__(self, peer: Peer, name: str) -> None:
        super().__init__(peer, name, [
            ("port.port_type", "DataOutPort"),
            ("dataport.data_type", peer.repo_id),
            ("dataport.subscription_type", ",".join(SUBSCRIPTIONS)),
            ("dataport.marshaling_types", "cdr"),
            ("dataport.dataflow_type", "push,pull"),
            ("dataport.interface_type", "corba_cdr"),
            ("dataport.interface_option.corba_cdr", ""),
            ("data_type", peer.repo_id),
        ])
        self.latest: tuple[int, Any] | None = None  # (sequence number, stub value) for pull

    def publish(self, cp: Any, conn: Connector) -> Any:
        flow = self.flow_of(cp)
        if flow is None:
            return RTC.BAD_PARAMETER
        if flow == "pull":  # one OutPortCdr per connector
            servant = OutPortCdr(self, conn)
            conn.servant_id = self.peer.poa.activate_object(servant)
            ref = self.peer.poa.id_to_reference(conn.servant_id)
            cp.properties.append(nv("dataport.corba_cdr.outport_ior", self.peer.orb.object_to_string(ref)))
            cp.properties.append(SDOPackage.NameValue("dataport.corba_cdr.outport_ref",
                                                      CORBA.Any(OpenRTM._tc_OutPortCdr, ref)))
        return OK

    def subscribe(self, cp: Any, conn: Connector) -> Any:
        if self.flow_of(cp) != "push":
            return OK
        if conn.subscription not in SUBSCRIPTIONS:
            return RTC.RTC_ERROR  # the publisher cannot be made (§5.3)
        obj = None
        ior = nv_text(cp.properties, "dataport.corba_cdr.inport_ior")
        if ior:
            obj = self.peer.orb.string_to_object(ior)
        else:
            ref = nv_value(cp.properties, "dataport.corba_cdr.inport_ref")
            obj = ref if isinstance(ref, CORBA.Object) else None
        if obj is None or CORBA.is_nil(obj):
            return RTC.BAD_PARAMETER
        conn.consumer = obj._narrow(OpenRTM.InPortCdr)
        if conn.consumer is None:
            return RTC.BAD_PARAMETER
        if conn.subscription != "flush":
            threading.Thread(target=self.push_worker, args=(conn,), daemon=True, name=f"push {conn.id}").start()
        return OK

    def write(self, seq: int, value: Any) -> None:
        """One datum to every connector (OpenRTM's OutPort.write)."""
        self.latest = (seq, value)
        with self.lock:
            connectors = [c for c in self.connectors.values() if c.dataflow == "push" and c.consumer is not None]
        for c in connectors:
            if c.lost:  # CONNECTION_LOST seen by a worker: the next write disconnects (§6.5)
                self.disconnect(c.id)
            elif c.subscription == "flush":
                self.put(c, value)
            else:
                with c.wake:
                    c.pending = value
                    c.wake.notify()

    def put(self, c: Connector, value: Any) -> bool:
        """One put; True when it got an answer. An exception is CONNECTION_LOST: the connector is dropped."""
        if c.endian not in ("little", "big"):
            self.peer.log("write_failed", port=self.name, connector=c.id, status="UNKNOWN_ERROR")
            return True
        try:
            status = c.consumer.put(omniORB.cdrMarshal(self.peer.tc, value, c.little))
        except CORBA.Exception as e:
            self.peer.log("write_failed", port=self.name, connector=c.id, status="CONNECTION_LOST", error=repr(e))
            if c.subscription == "flush":
                self.disconnect(c.id)
            else:
                c.lost = True
            return False
        if status != OpenRTM.PORT_OK:
            self.peer.log("write_failed", port=self.name, connector=c.id, status=str(status))
        return status == OpenRTM.PORT_OK

    def push_worker(self, c: Connector) -> None:
        """new: send the newest datum as soon as there is one; periodic: at push_rate [Hz]. A failed datum
        stays pending and is sent again with the next one (push_policy new)."""
        period = 1.0 / max(c.push_rate, 0.1)
        while not c.closed and not c.lost:
            with c.wake:
                if c.subscription == "new":
                    c.wake.wait_for(lambda: c.pending is not None or c.closed, timeout=1.0)
                else:
                    c.wake.wait(period)
                value, c.pending = c.pending, None
            if value is not None and not c.closed and c.consumer is not None and not self.put(c, value):
                with c.wake:
                    if c.pending is None:
                        c.pending = value

    def pull(self, c: Connector) -> tuple[Any, bytes]:
        if self.latest is None or self.latest[0] == c.last_pulled:
            if self.peer.pull_empty == "bad_param":  # what OpenRTM-aist-Python 2.1.0 does (§6.6)
                raise CORBA.BAD_PARAM(omniORB.BAD_PARAM_WrongPythonType, CORBA.COMPLETED_NO)
            return OpenRTM.BUFFER_EMPTY, b""
        seq, value = self.latest
        c.last_pulled = seq
        return OpenRTM.PORT_OK, omniORB.cdrMarshal(self.peer.tc, value, c.little)


class OutPortCdr(OpenRTM__POA.OutPortCdr):
    def __init__(self, port: OutPort, conn: Connector) -> None:
        self.port, self.conn = port, conn

    def get(self) -> tuple[Any, bytes]:
        return self.port.pull(self.conn)


class RingBuffer:
    """The InPort's one buffer, shared by all its connectors (§6.4): length 8, full policy overwrite."""

    def __init__(self) -> None:
        self.items: deque[tuple[str, bytes]] = deque()
        self.length = 8
        self.full_policy = "overwrite"
        self.write_timeout = 1.0
        self.cond = threading.Condition()

    def configure(self, props: list[Any]) -> None:
        """Only the keys a connector carries are changed: an earlier policy persists (§6.4)."""
        with self.cond:
            if (v := nv_text(props, "dataport.buffer.length")) is not None:
                self.length = max(1, int(v))
            if (v := nv_text(props, "dataport.buffer.write.full_policy")) is not None:
                self.full_policy = v
            if (v := nv_text(props, "dataport.buffer.write.timeout")) is not None:
                self.write_timeout = float(v)

    def put(self, item: tuple[str, bytes]) -> Any:
        with self.cond:
            if len(self.items) >= self.length:
                if self.full_policy == "do_nothing":
                    return OpenRTM.BUFFER_FULL
                if self.full_policy == "block":
                    if not self.cond.wait_for(lambda: len(self.items) < self.length, self.write_timeout):
                        return OpenRTM.BUFFER_TIMEOUT
                else:
                    self.items.popleft()  # overwrite: the oldest goes
            self.items.append(item)
            return OpenRTM.PORT_OK

    def take_all(self) -> list[tuple[str, bytes]]:
        with self.cond:
            items = list(self.items)
            self.items.clear()
            self.cond.notify_all()
            return items


class InPortCdr(OpenRTM__POA.InPortCdr):
    def __init__(self, port: InPort, conn: Connector) -> None:
        self.port, self.conn = port, conn

    def put(self, data: bytes) -> Any:
        try:
            if self.conn.closed:
                return OpenRTM.PORT_ERROR
            return self.port.buffer.put((self.conn.id, bytes(data)))  # the payload is not checked (§6.4)
        except Exception:
            return OpenRTM.UNKNOWN_ERROR


class InPort(DataPort):
    port_type = "DataInPort"
    side = "inport"

    def __init__(self, peer: Peer, name: str) -> None:
        super().__init__(peer, name, [
            ("port.port_type", "DataInPort"),
            ("dataport.data_type", peer.repo_id),
            ("dataport.subscription_type", "Any"),
            ("dataport.marshaling_types", "cdr"),
            ("dataport.dataflow_type", "push,pull"),
            ("dataport.interface_type", "corba_cdr"),
            ("dataport.interface_option.corba_cdr", ""),
            ("data_type", peer.repo_id),
        ])
        self.buffer = RingBuffer()

    def publish(self, cp: Any, conn: Connector) -> Any:
        flow = self.flow_of(cp)
        if flow is None:
            return RTC.BAD_PARAMETER
        self.buffer.configure(cp.properties)
        if flow == "push":  # one InPortCdr per connector
            conn.servant_id = self.peer.poa.activate_object(InPortCdr(self, conn))
            ref = self.peer.poa.id_to_reference(conn.servant_id)
            cp.properties.append(nv("dataport.corba_cdr.inport_ior", self.peer.orb.object_to_string(ref)))
            cp.properties.append(SDOPackage.NameValue("dataport.corba_cdr.inport_ref",
                                                      CORBA.Any(OpenRTM._tc_InPortCdr, ref)))
        return OK

    def subscribe(self, cp: Any, conn: Connector) -> Any:
        if self.flow_of(cp) != "pull":
            return OK
        ior = nv_text(cp.properties, "dataport.corba_cdr.outport_ior")  # only the string is used (§5.3)
        if not ior:
            return RTC.BAD_PARAMETER
        conn.consumer = self.peer.orb.string_to_object(ior)._narrow(OpenRTM.OutPortCdr)
        return OK if conn.consumer is not None else RTC.BAD_PARAMETER

    def read_all(self) -> None:
        """Once per ACTIVE cycle: pull each pull connector, then take everything buffered."""
        with self.lock:
            connectors = dict(self.connectors)
        for c in connectors.values():
            if c.dataflow == "pull" and c.consumer is not None:
                try:
                    status, data = c.consumer.get()
                except CORBA.Exception:  # OpenRTM's empty get() raises BAD_PARAM; never disconnects (§6.6)
                    continue
                if status == OpenRTM.PORT_OK:
                    self.deliver(c, bytes(data))
        for cid, data in self.buffer.take_all():
            c = connectors.get(cid)
            if c is not None:
                self.deliver(c, data)

    def deliver(self, c: Connector, data: bytes) -> None:
        try:
            value = omniORB.cdrUnmarshal(self.peer.tc, data, c.little)
        except CORBA.Exception as e:
            self.peer.log("decode_error", port=self.name, connector=c.id, bytes=data.hex(), error=repr(e))
            return
        self.peer.log("received", port=self.name, connector=c.id, data=value.data,
                      tm=[value.tm.sec, value.tm.nsec], endian=c.endian)


# --- execution context (§9) ----------------------------------------------------------------------------------


class ExecutionContext(RTC__POA.ExecutionContextService):
    """A periodic EC owning one component; transitions are applied by its thread at the start of a cycle, and
    the call waits for them (sync_transition YES, transition_timeout 0.5 s)."""

    TRANSITION_TIMEOUT = 0.5

    def __init__(self, peer: Peer, rate: float) -> None:
        self.peer = peer
        self.rate = rate
        self.running = True
        self.state = RTC.INACTIVE_STATE
        self.requests: deque[Any] = deque()
        self.lock = threading.Condition()
        self.ref = peer.poa.id_to_reference(peer.poa.activate_object(self))
        self.thread = threading.Thread(target=self.run, daemon=True, name="ec")

    def run(self) -> None:
        deadline = time.monotonic()
        while not self.peer.stopping.is_set():
            with self.lock:
                while self.requests:
                    self.state = self.requests.popleft()
                    self.peer.log("state", state=str(self.state))
                    self.lock.notify_all()
                active = self.running and self.state == RTC.ACTIVE_STATE
            if active:
                self.peer.cycle()
            deadline += 1.0 / self.rate
            delay = deadline - time.monotonic()
            if delay < 0:
                deadline = time.monotonic()
            else:
                time.sleep(delay)

    def transition(self, c: Any, before: Any, after: Any) -> Any:
        if not c._is_equivalent(self.peer.ref):
            return RTC.BAD_PARAMETER
        with self.lock:
            if not self.running or self.state != before:
                return RTC.PRECONDITION_NOT_MET
            self.requests.append(after)
            if not self.lock.wait_for(lambda: self.state == after, self.TRANSITION_TIMEOUT):
                return RTC.RTC_ERROR  # still queued: applied at the next cycle all the same (§9.2)
        return OK

    def activate_component(self, c: Any) -> Any:
        return self.transition(c, RTC.INACTIVE_STATE, RTC.ACTIVE_STATE)

    def deactivate_component(self, c: Any) -> Any:
        return self.transition(c, RTC.ACTIVE_STATE, RTC.INACTIVE_STATE)

    def reset_component(self, c: Any) -> Any:
        return self.transition(c, RTC.ERROR_STATE, RTC.INACTIVE_STATE)

    def get_component_state(self, c: Any) -> Any:
        return self.state if c._is_equivalent(self.peer.ref) else RTC.CREATED_STATE

    def get_profile(self) -> Any:
        props = [nv("sync_transition", "YES"), nv("transition_timeout", str(self.TRANSITION_TIMEOUT)),
                 nv("type", "PeriodicExecutionContext"), nv("rate", f"{self.peer.initial_rate:g}")]
        return RTC.ExecutionContextProfile(RTC.PERIODIC, self.rate, self.peer.ref, [], props)

    def get_kind(self) -> Any:
        return RTC.PERIODIC

    def get_rate(self) -> float:
        return self.rate

    def set_rate(self, rate: float) -> Any:
        if not 0 < rate < float("inf"):
            return RTC.BAD_PARAMETER
        self.rate = rate
        return OK

    def is_running(self) -> bool:
        return self.running

    def start(self) -> Any:
        if self.running:
            return RTC.PRECONDITION_NOT_MET
        self.running = True
        return OK

    def stop(self) -> Any:
        if not self.running:
            return RTC.PRECONDITION_NOT_MET
        self.running = False
        return OK

    def add_component(self, c: Any) -> Any:
        return RTC.UNSUPPORTED

    def remove_component(self, c: Any) -> Any:
        return RTC.UNSUPPORTED


# --- configuration (§8) --------------------------------------------------------------------------------------


class Configuration(SDOPackage__POA.Configuration):
    def __init__(self, peer: Peer) -> None:
        self.sets: dict[str, dict[str, str]] = {
            "default": {"gain": "1"},
            "mode0": {"gain": "2"},
            "__widget__": {"gain": "text"},
            "__constraints__": {"gain": "0<=x<=10"},
        }
        self.active = "default"
        self.changed = False  # modified and not activated since: get_active_configuration_set → NotAvailable
        self.lock = threading.Lock()
        self.ref = peer.poa.id_to_reference(peer.poa.activate_object(self))

    def _set(self, name: str) -> Any:
        return SDOPackage.ConfigurationSet(name, "", [nv(k, v) for k, v in self.sets[name].items()])

    def get_configuration_sets(self) -> list[Any]:
        with self.lock:
            return [self._set(n) for n in self.sets]

    def get_configuration_set(self, config_id: str) -> Any:
        with self.lock:
            if config_id not in self.sets:
                raise SDOPackage.InternalError("No such ConfigurationSet")
            return self._set(config_id)

    def get_active_configuration_set(self) -> Any:
        with self.lock:
            if self.changed:
                raise SDOPackage.NotAvailable("Configuration set has been changed")
            return self._set(self.active)

    def set_configuration_set_values(self, cs: Any) -> bool:
        if not cs.id:
            raise SDOPackage.InvalidParameter("ID is empty")
        with self.lock:
            if cs.id not in self.sets:
                return False
            for p in cs.configuration_data:
                self.sets[cs.id][p.name] = str(p.value.value())
            self.changed = True
            return True

    def activate_configuration_set(self, config_id: str) -> bool:
        if not config_id:
            raise SDOPackage.InvalidParameter("ID is empty")
        with self.lock:
            if config_id.startswith("_") or config_id not in self.sets:
                raise SDOPackage.InternalError("Configuration::activate_configuration_set()")
            self.active, self.changed = config_id, False
            return True

    def add_configuration_set(self, cs: Any) -> bool:
        with self.lock:
            if cs.id in self.sets:
                return False
            self.sets[cs.id] = {p.name: str(p.value.value()) for p in cs.configuration_data}
            self.changed = True
            return True

    def remove_configuration_set(self, config_id: str) -> bool:
        return False  # only sets added at run time may go, and the tests need none removed

    def get_configuration_parameters(self) -> list[Any]:
        return []

    def get_configuration_parameter_values(self) -> list[Any]:
        return []


# --- the component (§3) --------------------------------------------------------------------------------------


class Peer(OpenRTM__POA.DataFlowComponent):
    def __init__(self, args: argparse.Namespace) -> None:
        self.name: str = args.name
        self.log = Log()
        self.stopping = threading.Event()
        self.pull_empty: str = args.pull_empty
        cls, self.datum = DATA_TYPES[args.type]
        self.stub = cls
        self.repo_id: str = cls._NP_RepositoryId
        self.tc = omniORB.findTypeCode(self.repo_id)
        self.initial_rate: float = args.rate
        self.orb = CORBA.ORB_init(
            ["peer", "-ORBendPoint", "giop:tcp:127.0.0.1:", "-ORBclientCallTimeOutPeriod", "10000", *args.orb_arg],
            CORBA.ORB_ID,
        )
        self.poa = self.orb.resolve_initial_references("RootPOA")
        self.ref = self.poa.id_to_reference(self.poa.activate_object(self))
        self.ec = ExecutionContext(self, args.rate)
        self.outport = OutPort(self, "out")
        self.inport = InPort(self, "in")
        self.ports = [self.outport, self.inport]
        self.config = Configuration(self)
        self.seq = 0
        self.poa._get_the_POAManager().activate()
        naming = self.orb.string_to_object(f"corbaloc:iiop:{args.nameserver}/NameService")
        self.naming = naming._narrow(CosNaming.NamingContext)
        self.binding = [CosNaming.NameComponent(self.name, "rtc")]
        self.naming.rebind(self.binding, self.ref)
        if args.activate:
            self.ec.state = RTC.ACTIVE_STATE
        self.ec.thread.start()

    def cycle(self) -> None:
        """One EC cycle while ACTIVE: read what arrived, write the next datum."""
        self.inport.read_all()
        value = self.stub(now(), self.datum(self.seq))
        self.outport.write(self.seq, value)
        self.seq += 1

    # RTObject

    def get_component_profile(self) -> Any:
        props = [
            ("implementation_id", "Peer"), ("type_name", "Peer"), ("description", "OpenRTM-style test peer"),
            ("version", "1.0.0"), ("vendor", "rtcpy tests"), ("category", "test"), ("activity_type", "PERIODIC"),
            ("max_instance", "1"), ("language", "Python"), ("lang_type", "SCRIPT"), ("instance_name", self.name),
            ("conf.default.gain", "1"), ("conf.mode0.gain", "2"),
            ("exec_cxt.periodic.type", "PeriodicExecutionContext"),
            ("exec_cxt.periodic.rate", f"{self.initial_rate:g}"), ("naming.formats", "%n.rtc"),
            ("naming.names", f"{self.name}.rtc"),
        ]
        return RTC.ComponentProfile(
            self.name, "Peer", "OpenRTM-style test peer", "1.0.0", "rtcpy tests", "test",
            [p.get_port_profile() for p in self.ports], None, [nv(k, v) for k, v in props],
        )

    def get_ports(self) -> list[Any]:
        return [p.ref for p in self.ports]

    def get_owned_contexts(self) -> list[Any]:
        return [self.ec.ref]

    def get_participating_contexts(self) -> list[Any]:
        return []

    def get_context(self, handle: int) -> Any:
        return self.ec.ref if handle == 0 else None

    def get_context_handle(self, cxt: Any) -> int:
        return 0 if cxt is not None and cxt._is_equivalent(self.ec.ref) else -1

    def is_alive(self, cxt: Any) -> bool:
        return cxt is not None and cxt._is_equivalent(self.ec.ref)

    def get_owned_organizations(self) -> list[Any]:
        return []

    def get_organizations(self) -> list[Any]:
        return []

    def get_configuration(self) -> Any:
        return self.config.ref

    def get_sdo_id(self) -> str:
        return self.name

    def get_sdo_type(self) -> str:
        return "OpenRTM-style test peer"

    def get_device_profile(self) -> Any:
        return SDOPackage.DeviceProfile("", "", "", "", [])

    def get_service_profiles(self) -> list[Any]:
        return []

    def get_status_list(self) -> list[Any]:
        return []

    def get_monitoring(self) -> Any:
        raise SDOPackage.InterfaceNotImplemented("Monitoring")

    def initialize(self) -> Any:
        return RTC.PRECONDITION_NOT_MET  # already initialised; never initialised twice (§3.1)

    def finalize(self) -> Any:
        return RTC.PRECONDITION_NOT_MET  # live: exit() is the way out

    def attach_context(self, cxt: Any) -> int:
        return -1  # this peer takes part in no foreign EC

    def detach_context(self, handle: int) -> Any:
        return RTC.BAD_PARAMETER

    def exit(self) -> Any:
        """§10: deactivate, disconnect every port (peers get notify_disconnect), stop, unbind, end."""
        with self.ec.lock:
            self.ec.state = RTC.INACTIVE_STATE
        for p in self.ports:
            p.disconnect_all()
        self.ec.running = False
        self.unbind()
        self.log("exit")
        self.stopping.set()
        return OK

    def unbind(self) -> None:
        with contextlib.suppress(CORBA.Exception):
            self.naming.unbind(self.binding)



def _ok(self: Peer, *args: Any) -> Any:
    return OK


# The ComponentAction callbacks: only a foreign EC would call them remotely (§3.1); they answer RTC_OK.
for _callback in ("on_initialize", "on_finalize", "on_startup", "on_shutdown", "on_activated", "on_deactivated",
                  "on_aborting", "on_error", "on_reset", "on_execute", "on_state_update", "on_rate_changed"):
    setattr(Peer, _callback, _ok)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--name", required=True, help="instance name; bound as <name>.rtc at the root")
    parser.add_argument("--nameserver", required=True, help="host:port of the naming service")
    parser.add_argument("--rate", type=float, default=20.0, help="EC rate [Hz] (0.1..1000)")
    parser.add_argument("--type", choices=sorted(DATA_TYPES), default="TimedLong", help="data type of both ports")
    parser.add_argument("--pull-empty", choices=("bad_param", "buffer_empty"), default="bad_param",
                        help="what get() does with no new datum: raise BAD_PARAM as OpenRTM 2.1.0, or BUFFER_EMPTY")
    parser.add_argument("--activate", action="store_true", help="start ACTIVE")
    parser.add_argument("--orb-arg", action="append", default=[], help="an omniORB option (repeat: name, value)")
    args = parser.parse_args(argv)
    if not 0.1 <= args.rate <= 1000:
        parser.error(f"--rate must be within 0.1..1000 Hz, got {args.rate}")
    peer = Peer(args)
    signal.signal(signal.SIGTERM, lambda *_: peer.stopping.set())  # killed: the binding stays (§2.1)
    signal.signal(signal.SIGINT, lambda *_: peer.stopping.set())
    print(f"READY {peer.name} {peer.orb.object_to_string(peer.ref)}", flush=True)
    while not peer.stopping.wait(0.2):
        pass
    time.sleep(0.05)  # let the reply of exit() go out
    peer.orb.shutdown(True)
    peer.orb.destroy()
    return 0


if __name__ == "__main__":
    sys.exit(main())
