"""Three trivial components for the example system (`systems/examples/`) and the framework's tests."""

from __future__ import annotations

from typing import Any

from idl_types import RTC
from rtcpy import ConfigModel, DataFlowComponent, InPort, OutPort


class ConstantSource(DataFlowComponent):
    """Writes `value`, then `value + step`, ... on `out` every cycle."""

    out = OutPort(RTC.TimedDouble)

    class Config(ConfigModel):
        value: float = 1.0
        step: float = 0.0

    def on_activated(self, ec_id: int) -> None:
        self.count = 0

    def on_execute(self, ec_id: int) -> None:
        v = self.config.value + self.count * self.config.step
        self.out.write(RTC.TimedDouble(RTC.Time.from_seconds(self.now()), v))
        self.count += 1


class Scaler(DataFlowComponent):
    """`out = inp · gain`, with the input's time stamp; raises when the input reaches `fail_above`."""

    inp = InPort(RTC.TimedDouble)
    out = OutPort(RTC.TimedDouble)

    class Config(ConfigModel):
        gain: float = 1.0
        fail_above: float = float("inf")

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
    """Keeps what arrives on `inp` (the last `keep` values)."""

    inp = InPort(RTC.TimedDouble)

    class Config(ConfigModel):
        keep: int = 1000

    def on_initialize(self) -> None:
        self.values: list[float] = []

    def on_execute(self, ec_id: int) -> None:
        while self.inp.is_new():
            v = self.inp.read()
            assert v is not None
            self.values.append(v.data)
        del self.values[: -self.config.keep]

    def extra_status(self) -> dict[str, Any]:
        return {"received": len(self.values), "last": self.values[-1] if self.values else None}
