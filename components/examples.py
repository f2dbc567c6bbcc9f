"""Three trivial components for the example system (`systems/examples/`) and the framework's tests."""

from __future__ import annotations

from typing import Any

from rtcpy import ConfigModel, DataFlowComponent, InPort, OutPort, param
from rtcpy_idl import RTC

MAX_KEEP = 100_000  # values a Recorder may keep (a Python float in a list costs about 32 bytes: ~3 MB)


class ConstantSource(DataFlowComponent):
    """Writes `value`, then `value + step`, ... on `out` every cycle."""

    out = OutPort(RTC.TimedDouble)

    class Config(ConfigModel):
        value: float = param(1.0, ge=-1e9, le=1e9, description="the first value written")
        step: float = param(0.0, ge=-1e9, le=1e9, description="added to the value at every cycle")

    def on_activated(self, ec_id: int) -> None:
        self.count = 0

    def on_execute(self, ec_id: int) -> None:
        v = self.config.value + self.count * self.config.step
        self.out.write(RTC.TimedDouble(RTC.Time.from_seconds(self.now()), v))
        self.count += 1


class Scaler(DataFlowComponent):
    """`out = inp · gain`, with the input's time stamp; raises when the input exceeds `fail_above`."""

    inp = InPort(RTC.TimedDouble)
    out = OutPort(RTC.TimedDouble)

    class Config(ConfigModel):
        gain: float = param(1.0, ge=-1e9, le=1e9, description="the factor applied to every input")
        fail_above: float = param(
            float("inf"), allow_inf=True, description="on_execute raises above this input (a test hook); inf: never"
        )

    def on_execute(self, ec_id: int) -> None:
        while self.inp.is_new():
            v = self.inp.read()
            assert v is not None
            if v.data > self.config.fail_above:
                raise ValueError(f"input {v.data} above fail_above {self.config.fail_above}")
            self.out.write(RTC.TimedDouble(v.tm, v.data * self.config.gain))

    def status_text(self) -> str:
        return f"gain={self.config.gain:g}"


class Recorder(DataFlowComponent):
    """Keeps the last `keep` values that arrive on `inp` (none with keep = 0), and counts them all."""

    inp = InPort(RTC.TimedDouble)

    class Config(ConfigModel):
        keep: int = param(1000, ge=0, le=MAX_KEEP, description="how many of the newest values are kept")

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.values: list[float] = []  # the newest `keep` values, oldest first
        self.received = 0

    def on_execute(self, ec_id: int) -> None:
        while self.inp.is_new():
            v = self.inp.read()
            assert v is not None
            self.values.append(v.data)
            self.received += 1
        del self.values[: max(0, len(self.values) - self.config.keep)]

    def extra_status(self) -> dict[str, Any]:
        return {"received": self.received, "kept": len(self.values), "last": self.values[-1] if self.values else None}
