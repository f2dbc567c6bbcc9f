"""ObstacleMonitor's state machine, stepped with explicit times."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rtcpy_components.geometry import free_arc_length
from rtcpy_components.obstacle_monitor import RELEASE_HOLD_MAX, MonitorStateMachine, release_hold
from rtcpy_idl.iis import State

P = dict(body_radius=0.25, acceleration=0.5, space=0.5, interval_length=0.3, waittime=5.0, obstacle_timeout=0.5)
GO = (0.5, 0.0)  # d_stop = 0.25 + 0.5 = 0.75; blocked when s_free ≤ 0.75
NONE = np.zeros((0, 3))


def at(x: float, y: float = 0.0, r: float = 0.05) -> np.ndarray:
    return np.array([[x, y, r]])


def run(m: MonitorStateMachine, steps: list[tuple[float, np.ndarray | None]], cmd=GO) -> list[State]:
    out = []
    for t, obs in steps:
        out.append(m.step(t, cmd, obs, t if obs is not None else None, t).state)
    return out


def test_initial_until_both_inputs() -> None:
    m = MonitorStateMachine(**P)
    d = m.step(0.0, None, at(3), 0.0)
    assert d.state is State.INITIAL and d.zero_velocity and d.side == "stp"
    assert m.step(0.1, GO, None, None).state is State.INITIAL


def test_no_obstacle_running_warning() -> None:
    m = MonitorStateMachine(**P)
    assert run(m, [(0, NONE)]) == [State.NO_OBSTACLE]
    assert run(m, [(0.1, at(0.5, 2.0))]) == [State.RUNNING]  # beside the path
    # s_free = 1.5 − 0.3 = 1.2: beyond d_stop 0.75, within 2·0.75 + 0.3
    d = m.step(0.2, GO, at(1.5), 0.2, 0.2)
    assert d.state is State.WARNING and d.side == "stp" and not d.is_stop


def test_stop_waiting_then_clear_is_running() -> None:
    """A person crosses and walks away: STOP → WAITING → RUNNING, never AVOID."""
    m = MonitorStateMachine(**P)
    states = run(m, [(0.0, at(0.8)), (0.1, at(0.8)), (2.0, at(0.8)), (3.0, at(0.8, 3.0))])
    assert states == [State.STOP, State.WAITING, State.WAITING, State.RUNNING]


def avoiding(m: MonitorStateMachine) -> float:
    """Bring m into AVOID (a box that stays 0.8 m ahead, waittime 5 s); the time [s] it entered AVOID."""
    assert run(m, [(0.0, at(0.8)), (1.0, at(0.8)), (4.99, at(0.8))]) == [State.STOP, State.WAITING, State.WAITING]
    d = m.step(5.0, GO, at(0.8), 5.0, 5.0)
    assert d.state is State.AVOID and d.side == "avd" and not d.zero_velocity and not d.is_stop
    return 5.0


def test_waittime_expiry_goes_to_avoid_and_hysteresis_out() -> None:
    """A box that stays: STOP → WAITING → after waittime AVOID (avoid side) → RUNNING once the commanded arc is
    clear beyond the warning horizon 2·d_stop + interval_length = 1.8 m with `space` kept around the body too
    (contact at body_radius + space + r = 0.8 m), and has been for interval_length / vx = 0.6 s."""
    m = MonitorStateMachine(**P)
    t = avoiding(m)
    # clear by more than d_stop + interval_length (the old rule released here), not beyond the horizon: AVOID
    assert m.step(t + 0.1, GO, at(1.5), t + 0.1, t + 0.1).state is State.AVOID  # s_free 1.2 m; with space 0.7
    assert m.step(t + 0.2, GO, at(2.5), t + 0.2, t + 0.2).state is State.AVOID  # 1.7 m with space: still near
    for dt in (0.3, 0.5, 0.85):  # 2.2 m with space: clear; held from t + 0.3 for 0.6 s
        assert m.step(t + dt, GO, at(3.0), t + dt, t + dt).state is State.AVOID
    d = m.step(t + 0.9, GO, at(3.0), t + 0.9, t + 0.9)
    assert d.state is State.RUNNING and d.side == "stp"


def test_a_clear_spell_shorter_than_the_hold_does_not_release() -> None:
    m = MonitorStateMachine(**P)
    t = avoiding(m)
    for dt, obstacle in [(0.1, at(3.0)), (0.5, at(3.0)), (0.6, at(1.5)), (0.8, at(3.0)), (1.2, at(3.0))]:
        assert m.step(t + dt, GO, obstacle, t + dt, t + dt).state is State.AVOID, dt  # the hold starts again
    assert m.step(t + 1.4, GO, at(3.0), t + 1.4, t + 1.4).state is State.RUNNING  # 0.6 s after t + 0.8


def test_a_robot_beside_a_post_is_not_released_to_turn_into_it() -> None:
    """Issue 14: AVOID ended beside a post; the path follower's next command curved into it (contact 1.07 m along
    its arc, beyond d_stop + interval_length = 0.96 m, which released). Now the monitor keeps AVOID."""
    m = MonitorStateMachine(**P)
    t = avoiding(m)
    post, cmd = at(0.9, -0.7), (0.4, -0.3)  # front-right; the command turns right, toward the goal
    d_stop = 0.4**2 / (2 * 0.5) + 0.5
    assert free_arc_length(*cmd, post, 0.25) > d_stop + 0.3  # what the old hysteresis released on
    states = [m.step(t + k * 0.1, cmd, post, t + k * 0.1, t + k * 0.1).state for k in range(1, 30)]
    assert set(states) == {State.AVOID}
    # a pure rotation goes nowhere: it never ends AVOID, however long the scene is clear
    assert {m.step(t + k * 0.1, (0.0, 1.0), NONE, t + k * 0.1, t + k * 0.1).state for k in range(30, 60)} == {
        State.AVOID
    }


def test_stale_or_missing_obstacles_stop_with_zero_velocity() -> None:
    m = MonitorStateMachine(**P)
    assert m.step(0.0, GO, NONE, 0.0, 0.0).state is State.NO_OBSTACLE
    d = m.step(0.6, GO, NONE, 0.0, 0.0)  # the newest list is 0.6 s old
    assert d.state is State.STOP and d.zero_velocity and d.is_stop
    d = m.step(0.7, GO, NONE, 0.7, 0.7)  # fresh again
    assert d.state is State.NO_OBSTACLE and not d.zero_velocity
    d = m.step(1.5, GO, NONE, 1.45, 0.7)  # stamped recently but nothing arrived for 0.8 s
    assert d.state is State.STOP and d.zero_velocity


def test_state_changes_flagged() -> None:
    m = MonitorStateMachine(**P)
    assert m.step(0, GO, NONE, 0, 0).changed
    assert not m.step(0.1, GO, NONE, 0.1, 0.1).changed


def test_stop_and_waiting_send_zero_themselves() -> None:
    """Defence in depth: the monitor does not rely on CollisionDetection to stop the robot while isStop."""
    m = MonitorStateMachine(**P)
    decisions = [m.step(t, GO, at(0.8), t, t) for t in (0.0, 0.1, 2.0)]
    assert [d.state for d in decisions] == [State.STOP, State.WAITING, State.WAITING]
    assert all(d.zero_velocity and d.is_stop and d.side == "stp" for d in decisions)
    released = m.step(3.0, GO, at(0.8, 3.0), 3.0, 3.0)
    assert released.state is State.RUNNING and not released.zero_velocity


def test_non_finite_command_or_obstacles_are_a_stop() -> None:
    nan, inf = float("nan"), float("inf")
    for command, obstacles in [((nan, 0.0), NONE), ((0.5, inf), NONE), (GO, at(nan)), (GO, np.array([[1, 2, inf]]))]:
        m = MonitorStateMachine(**P)
        assert m.step(0.0, GO, NONE, 0.0, 0.0).state is State.NO_OBSTACLE
        d = m.step(0.1, command, obstacles, 0.1, 0.1)
        assert d.state is State.STOP and d.zero_velocity, (command, obstacles)


def test_the_release_hold_is_capped_for_a_slow_command() -> None:
    """interval_length / vx grew to 30 s for a 0.01 m/s command near the goal; the hold is at most 1 s
    (RELEASE_HOLD_MAX), and a fast command keeps its interval_length / vx."""
    assert release_hold(0.3, 0.01) == RELEASE_HOLD_MAX == 1.0
    assert release_hold(0.3, 0.5) == 0.3 / 0.5
    m = MonitorStateMachine(**P)
    t = avoiding(m)
    slow = (0.01, 0.0)
    states = [m.step(t + k * 0.1, slow, at(3.0), t + k * 0.1, t + k * 0.1).state for k in range(1, 13)]
    assert states[:10] == [State.AVOID] * 10 and states[10] is State.RUNNING  # clear from t + 0.1, 1 s later


# -- extension keep_clear (issue 14: corridor_w24_s3 passed a doorway's edge at 0.077 m in RUNNING) -------------
def test_keep_clear_blocks_an_arc_that_would_pass_too_close_beside_the_body() -> None:
    """A post 0.6 m ahead, 0.35 m to the side (its edge 0.3 m from the path, 0.05 m beyond the 0.25 m body): the
    seed's rule (contact at body_radius) lets the robot drive past it; keep_clear 0.15 stops it, then AVOID."""
    post = at(0.6, 0.35)
    assert run(MonitorStateMachine(**P), [(0.0, post)]) == [State.RUNNING]  # the default: the seed's rule
    m = MonitorStateMachine(**P, keep_clear=0.15)
    assert run(m, [(0.0, post), (0.1, post), (5.1, post)]) == [State.STOP, State.WAITING, State.AVOID]
    assert run(MonitorStateMachine(**P, keep_clear=0.15), [(0.0, at(0.6, 0.5))]) == [State.RUNNING]  # 0.2 m


@settings(max_examples=200, deadline=None)
@given(
    x=st.floats(-1.0, 3.0),
    y=st.floats(-1.5, 1.5),
    r=st.floats(0.01, 0.3),
    va=st.floats(-1.0, 1.0),
    keep=st.floats(0.0, 0.5),
)
def test_keep_clear_only_adds_blocks_and_zero_is_the_seeds_rule(x, y, r, va, keep) -> None:
    """Whatever the obstacle: keep_clear 0 decides as the seed's rule (s_free ≤ d_stop, contact at body_radius);
    any keep_clear blocks wherever the seed's rule does, and where it blocks alone, the arc comes within
    body_radius + keep_clear + r of the obstacle within d_stop."""
    obs = np.array([[x, y, r]])
    if np.hypot(x, y) < P["body_radius"] + r:  # inside the body: not a scene the monitor sees
        return
    d_stop = 0.5**2 / (2 * P["acceleration"]) + P["space"]
    seed = free_arc_length(0.5, va, obs, P["body_radius"]) <= d_stop
    first = MonitorStateMachine(**P).step(0.0, (0.5, va), obs, 0.0, 0.0).state
    assert (first is State.STOP) == seed
    kept = MonitorStateMachine(**P, keep_clear=keep).step(0.0, (0.5, va), obs, 0.0, 0.0).state
    assert seed <= (kept is State.STOP)
    if kept is State.STOP and not seed:
        assert free_arc_length(0.5, va, obs, P["body_radius"] + keep) <= d_stop


def test_a_keep_clear_beyond_space_is_kept_when_leaving_avoid() -> None:
    """keep_clear 0.6 > space 0.5: AVOID does not hand back a command that would be blocked again at once."""
    m = MonitorStateMachine(**P, keep_clear=0.6)
    avoiding(m)
    beside = at(1.5, 0.85)  # 0.55 m beyond the body beside the path, within 1.8 m: clear of space, not keep_clear
    states = [m.step(t, GO, beside, t, t).state for t in (5.1, 5.5, 6.0, 7.0)]
    assert states == [State.AVOID] * 4
    ok = [m.step(t, GO, at(2.5, 1.5), t, t).state for t in (7.1, 7.5, 8.0, 8.5)]
    assert ok[-1] is State.RUNNING
