"""Issue 9, S4 item 2: a narrow window declared behind the robot (Urg_to_Obstacles0.urg_pos_x = -1, the scan
±14° about ahead) passed the coverage check, which looked only along the path, and a person crossing from the
side was hit: nothing beside the path was seen before it was in it. The check now requires the scan to hold the
path and what can cross into it at CROSSING_SPEED (1.5 m/s) while the stack reacts and brakes
(rtcpy_components.safety, Corridor.envelope). End to end on the virtual clock, in a world where a person crosses
at 1 m/s: that configuration, run with the checks bypassed, hits the person, and is refused; the shipped
avoid.yaml passes the check and does not."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rtcpy import SourceError, load_system
from rtcpy._system import checks
from rtcpy_components.safety import CROSSING_SPEED, Corridor

from .conftest import ROOT

AVOID = ROOT / "systems" / "avoid.yaml"
NARROW_BEHIND = [
    ("Urg_to_Obstacles0", "urg_pos_x", "-1"),
    ("LRFCapture_URG0", "start_deg", "76"),  # 90° ± 14°: the sensor's front, 3-o'clock CCW convention
    ("LRFCapture_URG0", "end_deg", "104"),
]


def _crossing_world(tmp_path: Path) -> Path:
    """A person crossing the robot's way at x = 3 m, right to left at 1 m/s, from t = 4 s."""
    f = tmp_path / "crossing_fast.yaml"
    f.write_text(
        "robot: {start: [0.0, 0.0, 0.0], radius: 0.25}\n"
        "waypoints: [[7.0, 0.0]]\n"
        "movers:\n"
        "  - {radius: 0.25, path: [[3.0, -2.5], [3.0, 2.5]], speed: 1.0, start_time: 4.0}\n"
    )
    return f


def _overrides(world: Path, extra: list[tuple[str, str, str]]) -> list[tuple[str, str, str]]:
    return [
        ("Simulator0", "world", str(world)),
        ("PathFollower0", "world", str(world)),
        ("Simulator0", "urg_device", "mem:side-entry"),
        ("LRFCapture_URG0", "device_port", "mem:side-entry"),
        *extra,
    ]


def _collisions(vrun, overrides: list[tuple[str, str, str]], tmp_path: Path) -> tuple[int, float]:
    async def main() -> tuple[int, float]:
        system = load_system(AVOID, overrides=overrides)
        await system.start()
        try:
            await asyncio.sleep(14.0)  # virtual: the person has crossed, the robot is past x = 3 m
            report = system.components["Simulator0"].report(tmp_path)
        finally:
            await system.stop()
        return report["collisions"], report["min_clearance_m"]

    return vrun(main())


def test_a_narrow_window_behind_the_robot_hits_a_crossing_person_and_is_refused(
    vrun, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    world = _crossing_world(tmp_path)
    with pytest.raises(SourceError) as e:
        load_system(AVOID, overrides=_overrides(world, NARROW_BEHIND))
    text = str(e.value)
    assert "LRFCapture_URG0.start_deg: the scan faces -14°..14°" in text, text
    assert "the path ahead and its sides lie at" in text and "a person crossing at 1.5 m/s" in text
    # what the refusal prevents: the same system with the checks bypassed hits the person
    monkeypatch.setattr(checks, "system_checks", lambda: (("min_rate", checks.rate_problems),))
    hits, _ = _collisions(vrun, _overrides(world, NARROW_BEHIND), tmp_path)
    assert hits >= 1


def test_the_shipped_system_passes_and_keeps_clear_of_the_crossing_person(vrun, tmp_path: Path) -> None:
    hits, clearance = _collisions(vrun, _overrides(_crossing_world(tmp_path), []), tmp_path)
    assert hits == 0 and clearance > 0.05


def test_every_shipped_lrf_mode_holds_the_side_envelope() -> None:
    """mode1 (the front 180°) is the narrowest shipped set: the envelope's widest direction from the centre,
    its bend at (0.49 m, ±1.61 m), is at 73°, inside ±90°."""
    for mode in ("mode0", "mode1", "mode2"):
        load_system(AVOID, config_sets={"LRFCapture_URG0": mode})


def _on_or_inside(points: list[tuple[float, float]], x: float, y: float, eps: float = 1e-9) -> bool:
    """Whether (x, y) is inside the convex polygon `points` (CCW) or on its edge."""
    pairs = zip(points, points[1:] + points[:1], strict=True)
    return all((bx - ax) * (y - ay) - (by - ay) * (x - ax) >= -eps for (ax, ay), (bx, by) in pairs)


@settings(max_examples=300, deadline=None)
@given(
    x=st.floats(0.0, 1.0),
    lateral=st.floats(0.0, 1.0),
    side=st.sampled_from([-1.0, 1.0]),
    speed=st.floats(0.05, 2.0),
    accel=st.floats(0.1, 3.0),
    reaction=st.floats(0.0, 0.3),
)
def test_whatever_enters_the_path_before_the_robot_passes_is_inside_the_envelope(
    x: float, lateral: float, side: float, speed: float, accel: float, reaction: float
) -> None:
    """Property: a person crossing at CROSSING_SPEED from lateral distance L beside the path enters it at
    t = L / CROSSING_SPEED; if the robot (speed for `reaction`, then braking at `accel`) has not stopped by then
    and its front has not passed the person's x, the person's start point is inside the envelope (or on its
    edge): so the scan that holds the envelope sees them before they are in the way."""
    r = 0.3
    stopping = speed / accel
    t_total = reaction + stopping
    stop_front = r + speed * reaction + speed * stopping / 2
    far = stop_front + 0.3
    corridor = Corridor(r, far, r, CROSSING_SPEED * t_total, stop_front)
    px = r + x * (far - r)
    dist = lateral * CROSSING_SPEED * t_total  # [m] beside the path
    t = dist / CROSSING_SPEED
    braking = max(0.0, t - reaction)
    front = r + speed * min(t, reaction) + speed * braking - accel * braking**2 / 2
    if front > px:
        return  # the robot's front is past: the person walks into its side, not into its way
    py = side * (r + dist)
    env = corridor.envelope().corners()
    assert _on_or_inside(env, px, py, 1e-7), (px, py, env)
