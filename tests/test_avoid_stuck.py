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


# -- the room's turns (ROOM_TURNS) are counted per new ground (issue 14's posts_g120_s3 and s4) -------------------
def room_turn(oa, driven: float, ground: float) -> bool:
    """The component sees a turn in place to keep the room with the robot `driven` [m] into the avoidance and
    `ground` [m] from where it began (Progress); whether it may keep the room afterwards."""
    oa.progress.driven, oa.progress.ground = driven, ground
    oa._count_room_turn()
    return oa._may_keep_room()


def test_turns_that_gain_no_ground_give_up_the_room_after_room_turns() -> None:
    from rtcpy_components.obstacle_avoidance import ROOM_TURNS, ObstacleAvoidance

    oa = ObstacleAvoidance("OA0")
    kept = [room_turn(oa, 0.5 * k, 0.0) for k in range(ROOM_TURNS)]  # 0.5 m driven between turns, no new ground
    assert kept == [True] * (ROOM_TURNS - 1) + [False]


def test_a_turn_broken_by_a_crawl_is_one_turn() -> None:
    """Before: each cycle of "room" after an "arc" crawl of millimetres counted as a new turn, so a single turn
    that dithered between the two used up ROOM_TURNS (posts_g120_s4 at 30.6 s: two "turns" 0.08 s apart)."""
    from rtcpy_components.obstacle_avoidance import ObstacleAvoidance

    oa = ObstacleAvoidance("OA0")
    assert all(room_turn(oa, 0.01 * k, 0.0) for k in range(20))  # 20 cycles, 0.19 m < interval_length in all
    assert oa.room_turns == 1


def test_new_ground_starts_the_count_afresh() -> None:
    """Before: the count ran over the whole avoidance, so the path follower turning the robot back toward the goal
    between two turns that each led on gave the room up (posts_g120_s3: the body-only tier at 0.097 m)."""
    from rtcpy_components.obstacle_avoidance import ObstacleAvoidance

    oa = ObstacleAvoidance("OA0")
    assert all(room_turn(oa, 1.0 * k, 0.3 * k) for k in range(10))  # each turn 0.3 m farther out
    assert oa.room_turns == 1
    assert not room_turn(oa, 11.0, 0.3 * 9) and oa.room_turns == 2  # no new ground since the last: counted
    oa.gave_up_room = True  # the body-only tier was chosen: not until an arc is open with room again
    assert not oa._may_keep_room()


def test_turns_a_little_less_than_interval_length_apart_give_the_room_up() -> None:
    """Before: room_driven moved at every turn, so turns 0.29 m apart (interval_length 0.3) were never a new one:
    200 turns, 57.7 m driven, and the room was still kept. The crawls between turns add up now."""
    from rtcpy_components.obstacle_avoidance import ROOM_TURNS, ObstacleAvoidance

    oa = ObstacleAvoidance("OA0")
    assert oa.config.interval_length == 0.3
    kept = [room_turn(oa, 0.29 * k, 0.0) for k in range(200)]
    assert oa.room_turns >= ROOM_TURNS and not kept[-1]
    assert kept.index(False) == 2  # the first turn, then 0.58 m driven since it: the second one counted


def test_the_room_is_not_kept_while_stuck() -> None:
    """Before: _may_keep_room answered True with Progress.stuck, whatever the count."""
    from rtcpy_components.obstacle_avoidance import ObstacleAvoidance

    oa = ObstacleAvoidance("OA0")
    assert room_turn(oa, 0.0, 0.0)  # one turn: the room may still be kept
    oa.progress.stuck = True
    assert not oa._may_keep_room()
    oa.progress.stuck = False
    assert oa._may_keep_room()
