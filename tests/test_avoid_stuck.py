"""ObstacleAvoidance's "no progress" report also catches a robot that moves but gains no ground (issue 14's
breaker: in a dead-end corridor, the closed end of a U, around a post inside which the goal lies, it dithered
or orbited in AVOID for 160 s and the report said nothing, because each 10 s window saw it move 0.3 m)."""

from __future__ import annotations

import math

from rtcpy_components.obstacle_avoidance import Progress

DT = 0.025  # [s] 40 Hz
TIMEOUT, DISTANCE = 10.0, 0.3  # stuck_timeout [s], interval_length [m]


def drive(progress: Progress, outputs: list[tuple[float, float]], t0: float = 0.0) -> list[bool]:
    """Feed one output per cycle; whether stuck after each."""
    seen = []
    for k, (vx, va) in enumerate(outputs):
        progress.add(t0 + k * DT, vx, va, fresh=(k == 0 and t0 == 0.0))
        seen.append(progress.judge(TIMEOUT, DISTANCE))
    return seen


def to_and_fro(seconds: float, amplitude_s: float = 2.0, speed: float = 0.3) -> list[tuple[float, float]]:
    """Forward `amplitude_s` seconds, turn about, back: a robot running up and down 0.6 m in a dead end."""
    out: list[tuple[float, float]] = []
    turn = int(math.pi / 1.0 / DT)  # half a turn at 1 rad/s
    while len(out) * DT < seconds:
        out += [(speed, 0.0)] * int(amplitude_s / DT) + [(0.0, 1.0)] * turn
    return out[: int(seconds / DT)]


def test_running_up_and_down_a_dead_end_is_stuck_after_the_timeout() -> None:
    seen = drive(Progress(), to_and_fro(40.0))
    first = seen.index(True) * DT
    assert 2 * TIMEOUT <= first <= 2 * TIMEOUT + 5, first  # no new ground for ROAM_TIMEOUTS · stuck_timeout
    assert seen[-1]


def test_orbiting_a_post_is_stuck() -> None:
    seen = drive(Progress(), [(0.4, 0.8)] * int(40 / DT))  # a circle of 0.5 m radius, 7.9 s a lap
    assert seen[-1] and not seen[int(15 / DT)]


def test_driving_on_into_new_ground_is_never_stuck_and_new_ground_ends_it() -> None:
    progress = Progress()
    assert not any(drive(progress, [(0.3, 0.05)] * int(60 / DT)))  # a wide arc: always farther from the start
    stuck = Progress()
    seen = drive(stuck, to_and_fro(25.0))
    assert seen[-1]
    seen = drive(stuck, [(0.4, 0.0)] * int(10 / DT), t0=25.0)  # straight out of the dead end
    assert not seen[-1]


def test_a_new_avoidance_starts_with_no_ground_and_not_stuck() -> None:
    progress = Progress()
    assert drive(progress, to_and_fro(30.0))[-1]
    progress.add(100.0, 0.3, 0.0, fresh=True)
    assert not progress.judge(TIMEOUT, DISTANCE) and progress.ground == 0.0
