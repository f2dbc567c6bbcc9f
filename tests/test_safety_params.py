"""Issue 9's "Done when", the parts tests/test_component_params.py left open (S4 item 6):

- at run time (`set_config`, what `rtcpy conf set` calls), on an instance of every component type: a random
  non-finite or out-of-range value of any parameter is refused, the message names the parameter and the bound
  it breaks (the number, "finite", or the length), and the instance's values stay exactly as they were;
- the velocity source the stack does not wrap, PathFollower: any in-range configuration, any finite pose and
  waypoints give a finite velocity within the configured limits (the other velocity components are judged by
  test_component_params' property, with their work per cycle counted)."""

from __future__ import annotations

import math
import re
from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st

import rtcpy
from rtcpy import ConfigurationError, DataFlowComponent, OutPort, ParameterInfo, connect, describe_parameters
from rtcpy_components.path_follower import PathFollower
from rtcpy_idl import IIS, RTC

from .test_component_params import CHECKED, TYPES, Sink, as_written, in_range, lower, non_finite, out_of_range, upper


def _bound_text(p: ParameterInfo, value: Any) -> str:
    """A pattern the refusal must hold: what bound `value` breaks."""
    if p.max_length is not None:
        return rf"at most {p.max_length} (characters|items)"
    v = float(value)
    if not math.isfinite(v):
        return "finite|NaN is not a value|valid integer"
    lo, _ = lower(p)
    hi, _ = upper(p)
    bound = lo if lo is not None and v <= lo else hi
    assert bound is not None
    forms = {f"{bound:g}", str(bound), repr(float(bound))}
    if float(bound).is_integer():
        forms.add(str(int(bound)))
    number = "|".join(re.escape(f) for f in forms)
    return rf"(greater|less) than( or equal to)? ({number})\b"


@settings(max_examples=400, deadline=None)
@given(data=st.data())
def test_a_bad_value_of_any_parameter_is_refused_at_run_time_naming_the_bound_and_keeping_the_old(data) -> None:
    type_name, p = data.draw(st.sampled_from(CHECKED), label="parameter")
    beyond = out_of_range(p) if p.max_length is not None else st.one_of(non_finite(p), out_of_range(p))
    raw = data.draw(beyond, label="value")
    bad = data.draw(as_written(raw), label="as written")
    component = TYPES[type_name](f"{type_name}0")
    before = component.config.model_dump()

    async def main() -> str:
        try:
            await component.set_config(p.name, bad)
        except ConfigurationError as e:
            return str(e)
        raise AssertionError(f"{type_name}.{p.name}={bad!r} was accepted")

    message = rtcpy.run(main(), clock="virtual")
    assert p.name in message
    assert re.search(_bound_text(p, raw), message), (message, p)
    assert component.config.model_dump() == before


class _PoseFeed(DataFlowComponent):
    pose = OutPort(IIS.TimedPose2D)


finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_any_in_range_path_follower_gives_a_finite_bounded_velocity(data) -> None:
    follower = PathFollower("PathFollower0")
    numeric = {p.name: in_range(p) for p in describe_parameters(PathFollower.Config) if p.type == "double"}
    values = data.draw(st.fixed_dictionaries(numeric), label="config")
    follower.config = follower.configuration.resolve("default", values)
    c = follower.config
    sink = Sink("S0")
    connect(follower.vel, sink.vel)
    pose_out = _PoseFeed("P0")
    connect(pose_out.pose, follower.pose)
    follower.waypoints = data.draw(st.lists(st.tuples(finite, finite), min_size=1, max_size=5), label="waypoints")
    follower.index, follower.reached = 0, False
    for _ in range(data.draw(st.integers(1, 4), label="cycles")):
        x, y, th = data.draw(finite), data.draw(finite), data.draw(st.floats(-100, 100))
        pose_out.pose.write(IIS.TimedPose2D(tm=RTC.Time.from_seconds(1.0), data=RTC.Pose2D(RTC.Point2D(x, y), th)))
        follower.on_execute(0)
        out = sink.vel.read_newest()
        assert out is not None
        vx, va = out.data.vx, out.data.va
        assert math.isfinite(vx) and math.isfinite(va)
        assert abs(vx) <= c.cruise_speed + 1e-12 and abs(va) <= c.max_turn_rate + 1e-12
