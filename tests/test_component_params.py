"""Parameters of every component type (issue 9 §1): declared with bounds, a unit and a one-line description;
non-finite and out-of-range values refused, the bound named and the old value kept; the seed's names, types and
defaults unchanged; and, for the four obstacle components, any combination of in-range values with any
obstacle scene gives finite velocities, no exception and a bounded amount of work."""

from __future__ import annotations

import contextlib
import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from unittest import mock

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import rtcpy_components.geometry as geometry
import rtcpy_components.obstacle_avoidance as avoidance
from rtcpy import (
    ConfigurationError,
    ConfigurationSets,
    DataFlowComponent,
    InPort,
    OutPort,
    ParameterInfo,
    SourceError,
    component_types,
    connect,
    describe_parameters,
    disconnect,
    load_system,
)
from rtcpy_components.collision_detection import CollisionDetection
from rtcpy_components.examples import Recorder, Scaler
from rtcpy_components.obstacle_avoidance import MAX_NEAREST, ObstacleAvoidance
from rtcpy_components.obstacle_monitor import ObstacleMonitor
from rtcpy_components.urg_to_obstacles import MAX_SCAN_POINTS, ScanGeometry, Urg_to_Obstacles
from rtcpy_components.velocity import FAR, MAX_OBSTACLES
from rtcpy_idl import IIS, RTC

from .conftest import ROOT

TYPES = {name: ep.load() for name, ep in sorted(component_types().items())}
PARAMETERS = [(t, p) for t, cls in TYPES.items() for p in describe_parameters(cls.Config)]
CHECKED = [(t, p) for t, p in PARAMETERS if p.type in ("double", "int") or p.max_length is not None]


def ids(pair: tuple[str, ParameterInfo]) -> str:
    return f"{pair[0]}.{pair[1].name}"


def lower(p: ParameterInfo) -> tuple[float | None, bool]:
    """(bound, inclusive)"""
    return (p.ge, True) if p.ge is not None else (p.gt, False)


def upper(p: ParameterInfo) -> tuple[float | None, bool]:
    return (p.le, True) if p.le is not None else (p.lt, False)


# -- declared ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("type_name", TYPES)
def test_every_parameter_has_bounds_and_a_one_line_description(type_name: str) -> None:
    missing = []
    for p in describe_parameters(TYPES[type_name].Config):
        if not p.description or "\n" in p.description:
            missing.append(f"{p.name}: no one-line description")
        bounded = lower(p)[0] is not None and upper(p)[0] is not None
        if p.type in ("double", "int") and not p.allow_inf and not bounded:
            missing.append(f"{p.name}: {p.type} without a lower and an upper bound")
        sized = (p.type == "string" and not p.choices) or p.type.startswith("list")
        if sized and p.max_length is None:
            missing.append(f"{p.name}: {p.type} without max_length")
    assert not missing, f"{type_name}: " + "; ".join(missing)


# The seed's tables (3.2.4, 3.3.4, 3.4.1, 3.5.4): name → (type, default, unit); then the extensions.
SEED: dict[str, dict[str, tuple[str, Any, str]]] = {
    "Urg_to_Obstacles": {
        "obstacle_max_radius": ("double", 0.05, "m"),
        "max_dist": ("double", 3.0, "m"),
        "urg_res": ("double", 0.25, "deg"),
        "urg_anglefront": ("int", 540, "step"),
        "urg_anglemin": ("int", 0, "step"),
        "urg_pos_x": ("double", 0.0, "m"),
        "urg_pos_y": ("double", 0.0, "m"),
        "urg_pos_theta": ("double", 0.0, "rad"),
        "blind_sector": ("double", 45.0, "deg"),  # extensions from here
        "blind_fraction": ("double", 0.25, "1"),
        "blind_wedge": ("double", 5.0, "deg"),
        "urg_dmin": ("int", 20, "mm"),
    },
    "ObstacleMonitor": {
        "body_radius": ("double", 0.1, "m"),
        "speed_weight": ("double", 0.3, ""),
        "turn_weight": ("double", 0.3, ""),
        "length_weight": ("double", 0.3, ""),
        "interval_length": ("double", 0.3, "m"),
        "space": ("double", 0.5, "m"),
        "acceleration": ("double", 0.1, "m/s²"),
        "point_thread_1": ("double", 400.0, ""),
        "point_thread_2": ("double", 550.0, ""),
        "waittime": ("double", 5.0, "s"),
        "obstacle_timeout": ("double", 0.5, "s"),  # extension
        "keep_clear": ("double", 0.0, "m"),  # extension
    },
    "CollisionDetection": {
        "body_radius": ("double", 0.5, "m"),
        "acceleration": ("double", 0.1, "m/s²"),
        "space": ("double", 0.5, "m"),
        "interval_length": ("double", 0.3, "m"),
    },
    "ObstacleAvoidance": {
        "body_radius": ("double", 0.1, "m"),
        "speed_weight": ("double", 0.3, ""),
        "turn_weight": ("double", 0.3, ""),
        "length_weight": ("double", 0.3, ""),
        "interval_length": ("double", 0.3, "m"),
        "space": ("double", 0.5, "m"),
        "acceleration": ("double", 0.1, "m/s²"),
        "max_speed": ("double", 0.5, "m/s"),  # extensions from here
        "max_turn_rate": ("double", 1.0, "rad/s"),
        "turn_acceleration": ("double", 1.0, "rad/s²"),
        "predict_time": ("double", 3.0, "s"),
        "speed_samples": ("int", 20, ""),
        "turn_samples": ("int", 20, ""),
        "stuck_timeout": ("double", 10.0, "s"),
    },
}


@pytest.mark.parametrize("type_name", SEED)
def test_names_types_defaults_and_units_are_the_seeds(type_name: str) -> None:
    found = {p.name: (p.type, p.default, p.unit) for p in describe_parameters(TYPES[type_name].Config)}
    assert found == SEED[type_name]


@pytest.mark.parametrize("type_name", TYPES)
def test_defaults_are_valid(type_name: str) -> None:
    cls = TYPES[type_name]
    ConfigurationSets(cls.Config, "X0").resolve("default")


# -- refused ------------------------------------------------------------------------------------------------
def out_of_range(p: ParameterInfo) -> st.SearchStrategy[Any]:
    """Values beyond one of p's bounds (the bound itself where it is exclusive; longer than max_length)."""
    if p.max_length is not None:  # a string or a list: a long repeated character (a large random text is slow)
        return st.builds(lambda c, extra: c * (p.max_length + 1 + extra), st.characters(), st.integers(0, 40))
    choices = []
    lo, lo_inclusive = lower(p)
    hi, hi_inclusive = upper(p)
    if p.type == "int":
        if lo is not None:
            choices.append(st.integers(max_value=math.ceil(lo) - 1 if lo_inclusive else math.floor(lo)))
        if hi is not None:
            choices.append(st.integers(min_value=math.floor(hi) + 1 if hi_inclusive else math.ceil(hi)))
    else:
        finite = dict(allow_nan=False, allow_infinity=False)
        if lo is not None:
            choices.append(st.floats(max_value=lo, exclude_max=lo_inclusive, **finite))
        if hi is not None:
            choices.append(st.floats(min_value=hi, exclude_min=hi_inclusive, **finite))
    return st.one_of(choices) if choices else st.nothing()


def non_finite(p: ParameterInfo) -> st.SearchStrategy[float]:
    return st.sampled_from([math.nan, -math.nan] if p.allow_inf else [math.nan, math.inf, -math.inf])


def as_written(value: Any) -> st.SearchStrategy[Any]:
    """The value itself, or as text, the way `--set`, a .conf file or `rtcpy conf set` give it."""
    return st.sampled_from([value, str(value), repr(value)])


@settings(max_examples=25, deadline=None)
@given(data=st.data())
@pytest.mark.parametrize("pair", CHECKED, ids=ids)
def test_non_finite_and_out_of_range_values_are_refused(pair: tuple[str, ParameterInfo], data: st.DataObject) -> None:
    type_name, p = pair
    sets = ConfigurationSets(TYPES[type_name].Config, f"{type_name}0")
    beyond = out_of_range(p) if p.max_length is not None else st.one_of(non_finite(p), out_of_range(p))
    bad = data.draw(beyond.flatmap(as_written), label="value")
    with pytest.raises(ConfigurationError) as refused:
        sets.resolve("default", {p.name: bad})
    assert p.name in str(refused.value)
    assert sets.resolve("default").model_dump()[p.name] == p.default  # nothing changed


# The rows of issue 9's table that concern these components: each accepted and applied before, each a collision,
# a stall, a silent stop or an exception. (`nan`/`inf` were already refused by ConfigModel; the rest were not.)
ROWS = [
    ("CollisionDetection0", "acceleration", "-1", "greater than or equal to 0.01"),
    ("CollisionDetection0", "space", "-10", "greater than or equal to 0"),
    ("CollisionDetection0", "body_radius", "nan", "finite"),
    ("CollisionDetection0", "acceleration", "nan", "finite"),
    ("ObstacleAvoidance0", "predict_time", "-1", "greater than or equal to 0.1"),
    ("ObstacleAvoidance0", "space", "-1", "greater than or equal to 0"),
    ("ObstacleAvoidance0", "acceleration", "-1", "greater than or equal to 0.01"),
    ("ObstacleAvoidance0", "body_radius", "nan", "finite"),
    ("ObstacleAvoidance0", "max_speed", "-1", "greater than or equal to 0.01"),
    ("ObstacleMonitor0", "obstacle_timeout", "inf", "finite"),
    ("ObstacleMonitor0", "obstacle_timeout", "1e9", "less than or equal to 2"),
    ("ObstacleAvoidance0", "acceleration", "0", "greater than or equal to 0.01"),
    ("ObstacleAvoidance0", "speed_samples", "0", "greater than or equal to 2"),
    ("ObstacleAvoidance0", "speed_samples", "1", "greater than or equal to 2"),
    ("ObstacleAvoidance0", "speed_samples", "-5", "greater than or equal to 2"),
    ("ObstacleMonitor0", "body_radius", "0", "greater than or equal to 0.01"),
    ("ObstacleMonitor0", "body_radius", "nan", "finite"),
    ("ObstacleAvoidance0", "speed_samples", "100000", "less than or equal to 24"),
    ("ObstacleAvoidance0", "speed_samples", "1000000", "less than or equal to 24"),
    ("ObstacleAvoidance0", "turn_samples", "100000", "less than or equal to 24"),
]


@pytest.mark.parametrize(("inst", "name", "value", "bound"), ROWS, ids=[f"{r[0]}.{r[1]}={r[2]}" for r in ROWS])
def test_the_issues_values_are_refused_at_start(inst: str, name: str, value: str, bound: str) -> None:
    with pytest.raises(SourceError) as refused:
        load_system(ROOT / "systems" / "avoid.yaml", overrides=[(inst, name, value)])
    message = str(refused.value)
    assert f"{name}={value!r}" in message and bound in message


def test_a_value_refused_at_run_time_names_the_bound_and_keeps_the_old_one(vrun) -> None:
    async def main() -> tuple[str, float]:
        s = load_system(ROOT / "systems" / "avoid.yaml")
        comp = s.components["ObstacleAvoidance0"]
        with pytest.raises(ConfigurationError) as refused:
            await comp.set_config("acceleration", "0")
        return str(refused.value), comp.config.acceleration

    message, kept = vrun(main())
    assert "acceleration='0'" in message and "greater than or equal to 0.01" in message
    assert kept == 0.5  # systems/avoid.yaml's


def test_nan_for_a_parameter_that_allows_inf_is_refused_by_name(vrun) -> None:
    """A breaker's case: NaN where ±inf is allowed was refused as `?=None: NaN is not a value` (the check ran on
    the whole model, so the refusal had no parameter); it names the parameter and keeps the old value."""

    async def main() -> tuple[str, float]:
        comp = Scaler("Scaler0")
        with pytest.raises(ConfigurationError) as refused:
            await comp.set_config("fail_above", "nan")
        return str(refused.value), comp.config.fail_above

    message, kept = vrun(main())
    assert "fail_above='nan'" in message and "NaN is not a value" in message and "?=" not in message
    assert kept == math.inf


# -- status before activation, Recorder -------------------------------------------------------------------
@pytest.mark.parametrize("type_name", TYPES)
def test_status_and_report_answer_before_activation(type_name: str, tmp_path: Path) -> None:
    comp = TYPES[type_name](f"{type_name}0", base_dir=tmp_path)
    assert isinstance(comp.status_text(), str)
    json.dumps(comp.extra_status())
    json.dumps(comp.report(tmp_path))


def test_recorder_keep_zero_keeps_nothing(vrun) -> None:
    """Defect 21: `del values[:-0]` kept everything."""

    class Source(DataFlowComponent):
        out = OutPort(RTC.TimedDouble)

    async def main() -> list[dict[str, Any]]:
        src = Source("S0")
        statuses = []
        for keep in (0, 2):
            rec = Recorder("R0")
            rec.config = rec.configuration.resolve("default", {"keep": keep})
            connection = connect(src.out, rec.inp)
            for i in range(5):
                src.out.write(RTC.TimedDouble(RTC.Time.from_seconds(i), float(i)))
            rec.on_execute(0)
            statuses.append({**rec.extra_status(), "values": list(rec.values)})
            disconnect(connection)
        return statuses

    nothing, two = vrun(main())
    assert nothing == {"received": 5, "kept": 0, "last": None, "values": []}
    assert two == {"received": 5, "kept": 2, "last": 4.0, "values": [3.0, 4.0]}


# -- any in-range values: finite, no exception, bounded work ----------------------------------------------
def in_range(p: ParameterInfo) -> st.SearchStrategy[Any]:
    lo, lo_inclusive = lower(p)
    hi, hi_inclusive = upper(p)
    if p.type == "int":
        assert lo is not None and hi is not None
        return st.integers(int(lo) + (not lo_inclusive), int(hi) - (not hi_inclusive))
    return st.floats(lo, hi, exclude_min=not lo_inclusive, exclude_max=not hi_inclusive)


def configs(cls: type[DataFlowComponent]) -> st.SearchStrategy[dict[str, Any]]:
    """Any combination of in-range values of cls's parameters; half of them at the default."""
    fields = {}
    for p in describe_parameters(cls.Config):
        fields[p.name] = st.one_of(st.just(p.default), in_range(p))
    return st.fixed_dictionaries(fields)


@st.composite
def scenes(draw: st.DrawFn) -> np.ndarray:
    """Obstacle circles (N, 3), from an empty list to MAX_OBSTACLES + 1; near, far, touching, huge and bad ones."""
    seed = draw(st.integers(0, 2**32 - 1))
    n = draw(st.one_of(st.integers(0, 40), st.sampled_from([MAX_NEAREST + 1, MAX_OBSTACLES, MAX_OBSTACLES + 1])))
    spread = draw(st.sampled_from([0.3, 1.0, 3.0, 30.0, FAR]))
    rng = np.random.default_rng(seed)
    xyr = np.column_stack(
        (rng.uniform(-spread, spread, n), rng.uniform(-spread, spread, n), rng.uniform(0, 0.1, n) * spread)
    )
    if n and draw(st.booleans()):  # a few values no sensor gives
        rows = rng.integers(0, n, size=max(1, n // 10))
        cols = rng.integers(0, 3, size=rows.size)
        xyr[rows, cols] = rng.choice([math.nan, math.inf, -math.inf, -1.0, 2 * FAR, -2 * FAR], size=rows.size)
    return xyr


any_finite = st.floats(allow_nan=False, allow_infinity=False)
commands = st.tuples(
    st.one_of(st.floats(-2, 2), any_finite, st.sampled_from([math.nan, math.inf])),
    st.one_of(st.floats(-3, 3), any_finite, st.sampled_from([math.nan, -math.inf])),
)


@contextlib.contextmanager
def counting_work() -> Iterator[list[int]]:
    """Counts the (command, obstacle) pairs given to free_arc_lengths: the unit of work of the arc model."""
    work = [0]
    real = geometry.free_arc_lengths

    def counted(vx: Any, va: Any, obstacles: np.ndarray, body_radius: float, *horizon: float) -> np.ndarray:
        work[0] += np.atleast_1d(vx).size * len(np.asarray(obstacles).reshape(-1, 3))
        return real(vx, va, obstacles, body_radius, *horizon)

    with mock.patch.object(geometry, "free_arc_lengths", counted), mock.patch.object(
        avoidance, "free_arc_lengths", counted
    ):
        yield work


class Feed(DataFlowComponent):
    vel = OutPort(IIS.TimedVelocity2D)
    obs = OutPort(RTC.TimedObstacles)


class Sink(DataFlowComponent):
    vel = InPort(IIS.TimedVelocity2D)
    vel_avd = InPort(IIS.TimedVelocity2D)


def wire(component: DataFlowComponent) -> tuple[Feed, Sink]:
    feed, sink = Feed("F0"), Sink("S0")
    connect(feed.vel, component.port("in_vel"))
    connect(feed.obs, component.port("obstacles"))
    if isinstance(component, ObstacleMonitor):
        connect(component.out_vel_stp, sink.vel)
        connect(component.out_vel_avd, sink.vel_avd)
    else:
        connect(component.port("out_vel"), sink.vel)
    return feed, sink


def budget(component: DataFlowComponent, n: int) -> int:
    """The pairs one cycle may cost (obstacle_avoidance's docstring): one pass over the list for the command's
    own arc, and for ObstacleAvoidance at most 4·(S·T + 1) + T + 1 arcs against at most MAX_NEAREST obstacles
    (each velocity pair's probe and own arc, with room and with the body, and the braking row)."""
    c = component.config
    if isinstance(component, ObstacleAvoidance):
        pairs = c.speed_samples * c.turn_samples + 1
        return n + (4 * pairs + c.turn_samples + 1) * min(n, MAX_NEAREST)
    return n


VELOCITY_COMPONENTS = [CollisionDetection, ObstacleAvoidance, ObstacleMonitor]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(data=st.data())
@pytest.mark.parametrize("cls", VELOCITY_COMPONENTS, ids=lambda c: c.__name__)
def test_any_in_range_values_and_scene_give_finite_velocities_and_bounded_work(
    cls: type[DataFlowComponent], data: st.DataObject
) -> None:
    component = cls(f"{cls.__name__}0")
    component.config = component.configuration.resolve("default", data.draw(configs(cls), label="config"))
    feed, sink = wire(component)
    clock = [100.0]
    component.now = lambda: clock[0]  # type: ignore[method-assign]
    component.on_activated(0)
    for _ in range(data.draw(st.integers(1, 4), label="cycles")):
        clock[0] += data.draw(st.sampled_from([0.025, 0.05, 0.3, 2.0]), label="dt")
        tm = RTC.Time.from_seconds(clock[0] - data.draw(st.sampled_from([0.0, 0.01, 1.0]), label="age"))
        xyr = data.draw(scenes(), label="obstacles")
        event(f"list of {'many' if len(xyr) > MAX_NEAREST else 'few'} obstacles")
        feed.obs.write(RTC.TimedObstacles.from_xyr(xyr, tm))
        vx, va = data.draw(commands, label="command")
        feed.vel.write(IIS.TimedVelocity2D(tm=tm, data=RTC.Velocity2D(vx, 0.0, va)))
        with counting_work() as work:
            component.on_execute(0)
        assert work[0] <= budget(component, len(xyr)), (work[0], len(xyr))
        out = sink.vel.read_newest() or sink.vel_avd.read_newest()
        assert out is not None and math.isfinite(out.data.vx) and math.isfinite(out.data.va)
        if not (math.isfinite(vx) and math.isfinite(va)):
            assert (out.data.vx, out.data.va) == (0.0, 0.0)
    assert component.extra_status()["nonfinite_outputs"] == 0  # the last guard never had to hide a bug


@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_any_in_range_values_and_scan_give_bounded_finite_circles(data: st.DataObject) -> None:
    component = Urg_to_Obstacles("Urg_to_Obstacles0")
    component.config = component.configuration.resolve("default", data.draw(configs(Urg_to_Obstacles)))
    c = component.config
    n = data.draw(st.one_of(st.integers(0, 50), st.sampled_from([1081, MAX_SCAN_POINTS])), label="length")
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    ranges = rng.choice([0, 19, 20, 500, 1000, 3000, 60000, 2**31 - 1, -(2**31)], size=n).astype(np.int32)
    ranges += rng.integers(0, 30, size=n).astype(np.int32) * (ranges > 0) * (ranges < 2**30)
    sensed = data.draw(st.booleans())
    geometry_ = (
        ScanGeometry(data.draw(st.floats(0.01, 1.0)), 0, data.draw(st.integers(-5000, 5000)))
        if sensed
        else component.configured_geometry()
    )
    circles = component.obstacles_for(ranges, geometry_)
    assert circles.shape[1] == 3 and len(circles) <= n and np.isfinite(circles).all()
    assert ((circles[:, 2] > 0) & (circles[:, 2] <= c.obstacle_max_radius + 1e-12)).all()
    reach = np.hypot(circles[:, 0] - c.urg_pos_x, circles[:, 1] - c.urg_pos_y)
    assert (reach <= c.max_dist + c.obstacle_max_radius + 1e-9).all()


def test_the_generic_tests_cover_our_types() -> None:
    """The tests above take every type of the `rtcpy.components` entry points, ours among them."""
    assert {"Urg_to_Obstacles", "ObstacleMonitor", "CollisionDetection", "ObstacleAvoidance", "Recorder"} <= set(TYPES)
