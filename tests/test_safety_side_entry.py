"""Issue 9, S4 item 2 as the reviewer judged it. The side envelope (the scan must hold the path widened by
CROSSING_SPEED × (reaction + v/a), Corridor.envelope) refused windows that behave safely: no consumer acts on
what it sees beside the path (ObstacleMonitor and CollisionDetection react to obstacles on the arc only), so a
crosser is met when they enter the path whatever the scan sees beside it. Measured (checks bypassed, a person
crossing at x = 3 m, 1.0 and 1.5 m/s, starting 1-7 s, 26 crossings): the full 270°, ±46° and ±50° windows at
the true mount collide in exactly the same crossings (the person walking into the robot, which nothing without
prediction avoids) and keep the same clearance in the others. So the envelope is a warning, logged at check and
run; what is refused is what the rules really catch, shown end to end here: a window that misses the path
itself (±14°: the robot hits the default world's box), and a sensor declared where it is not (urg_pos_x = -1,
the first version's example, whose collision came from the wrong mount: the mount rule refuses it)."""

from __future__ import annotations

import asyncio
import logging
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rtcpy import SourceError, load_system
from rtcpy._system import checks
from rtcpy_components.safety import CROSSING_SPEED, Corridor

from .conftest import ROOT

AVOID = ROOT / "systems" / "avoid.yaml"
NARROW = [  # ±14° about ahead (the sensor's front is 90°, 3-o'clock CCW convention), at the true mount
    ("LRFCapture_URG0", "start_deg", "76"),
    ("LRFCapture_URG0", "end_deg", "104"),
]
JUST_THE_PATH = [  # ±46°: the path ahead (±45° from the centre for the 0.3 m body) and hardly anything beside it
    ("LRFCapture_URG0", "start_deg", "44"),
    ("LRFCapture_URG0", "end_deg", "136"),
]
BYPASS = (("min_rate", checks.rate_problems),)  # every check but the rate's: to run what the rules refuse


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


def _collisions(
    vrun, overrides: list[tuple[str, str, str]], tmp_path: Path, seconds: float = 14.0
) -> tuple[int, float]:
    async def main() -> tuple[int, float]:
        system = load_system(AVOID, overrides=overrides)
        await system.start()
        try:
            await asyncio.sleep(seconds)  # virtual; 14 s: the person has crossed, the robot is past x = 3 m
            report = system.components["Simulator0"].report(tmp_path)
        finally:
            await system.stop()
        return report["collisions"], report["min_clearance_m"]

    return vrun(main())


def test_a_scan_of_just_the_path_is_accepted_with_a_warning_and_meets_a_crosser_as_the_full_one(
    vrun, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """Before: refused ("the path ahead and its sides lie at ..."). Now a warning that names the envelope, and the
    run keeps the same clearance from the crossing person as the shipped 270° window (0.18 m, 0 collisions)."""
    world = _crossing_world(tmp_path)
    with caplog.at_level(logging.WARNING, logger="rtcpy_components.safety"):
        load_system(AVOID, overrides=_overrides(world, JUST_THE_PATH))
    warned = [r.getMessage() for r in caplog.records if "the path ahead and its sides lie at" in r.getMessage()]
    assert warned and "a person crossing at 1.5 m/s" in warned[0] and "a warning" in warned[0], caplog.text
    narrow = _collisions(vrun, _overrides(world, JUST_THE_PATH), tmp_path)
    full = _collisions(vrun, _overrides(world, []), tmp_path)
    assert narrow[0] == full[0] == 0
    assert narrow[1] >= full[1] - 0.01 and full[1] > 0.05, (narrow, full)


def test_a_window_that_misses_the_path_is_refused_and_would_hit_the_box(
    vrun, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """What the corridor rule catches: ±14° at the true mount sees the path's middle, not its edges (±45° from
    the centre). Refused; run anyway (checks bypassed) in the default world, the robot hits the box."""
    device = [("Simulator0", "urg_device", "mem:narrow"), ("LRFCapture_URG0", "device_port", "mem:narrow")]
    with pytest.raises(SourceError) as e:
        load_system(AVOID, overrides=[*device, *NARROW])
    text = str(e.value)
    assert "LRFCapture_URG0.start_deg: the scan faces -14°..14°" in text and "the path ahead lies at" in text, text
    monkeypatch.setattr(checks, "system_checks", lambda: BYPASS)
    hits, clearance = _collisions(vrun, [*device, *NARROW], tmp_path, seconds=45.0)
    assert hits >= 1 and clearance < 0, (hits, clearance)


def test_a_sensor_declared_behind_the_robot_is_refused_by_the_mount_rule(tmp_path: Path) -> None:
    """The first version's example (urg_pos_x = -1 with a ±14° window) hit the crosser because every obstacle was
    placed 1 m from where it is: the mount rule refuses it, whatever the window."""
    for extra in ([("Urg_to_Obstacles0", "urg_pos_x", "-1"), *NARROW], [("Urg_to_Obstacles0", "urg_pos_x", "-1")]):
        with pytest.raises(SourceError, match="Urg_to_Obstacles0.urg_pos_x: the mount"):
            load_system(AVOID, overrides=_overrides(_crossing_world(tmp_path), extra))


def test_the_shipped_system_passes_and_keeps_clear_of_the_crossing_person(vrun, tmp_path: Path) -> None:
    hits, clearance = _collisions(vrun, _overrides(_crossing_world(tmp_path), []), tmp_path)
    assert hits == 0 and clearance > 0.05


def test_every_shipped_lrf_mode_holds_the_side_envelope(caplog: pytest.LogCaptureFixture) -> None:
    """mode1 (the front 180°) is the narrowest shipped set: the envelope's widest direction from the centre,
    its bend at (0.49 m, ±1.61 m), is at 73°, inside ±90°: no warning."""
    with caplog.at_level(logging.WARNING, logger="rtcpy_components.safety"):
        for mode in ("mode0", "mode1", "mode2"):
            load_system(AVOID, config_sets={"LRFCapture_URG0": mode})
    assert "its sides" not in caplog.text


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
