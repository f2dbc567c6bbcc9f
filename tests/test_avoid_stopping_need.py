"""ObstacleAvoidance's step 1 (pass a free command through) also needs the command's stopping distance: with a
short `predict_time` (in bounds) it passed a command the robot could not stop from in time (breaker, issue 14:
acceleration 0.1 m/s², predict_time 1.0 s collided in the post field)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rtcpy_components.geometry import free_arc_length
from rtcpy_components.obstacle_avoidance import plan_velocity

from .worldgen import avoid_params

SHIPPED = avoid_params()  # systems/avoid.yaml's ObstacleAvoidance0


def test_a_free_command_the_robot_cannot_stop_from_is_not_passed_through() -> None:
    post = np.array([[1.25, 0.0, 0.05]])  # free over 0.90 m; stopping from 0.4 m/s at 0.1 m/s² needs 0.95 m
    params = avoid_params(acceleration=0.1, predict_time=1.0)
    plan = plan_velocity(0.4, 0.0, post, params, last=(0.4, 0.0), dt=0.025)
    assert plan.kind != "command"
    assert plan.vx < 0.4


@settings(max_examples=200, deadline=None)
@given(
    vx=st.floats(0.01, 0.4),
    va=st.floats(-1.0, 1.0),
    x=st.floats(0.5, 3.0),
    y=st.floats(-1.0, 1.0),
    acceleration=st.floats(0.01, 2.0),
    predict_time=st.floats(0.1, 10.0),
)
def test_a_passed_command_can_always_stop_before_contact(vx, va, x, y, acceleration, predict_time) -> None:
    post = np.array([[x, y, 0.1]])
    params = avoid_params(acceleration=acceleration, predict_time=predict_time)
    plan = plan_velocity(vx, va, post, params, last=(vx, va), dt=0.025)
    if plan.kind == "command":
        need = vx * vx / (2 * acceleration) + SHIPPED.space
        assert free_arc_length(vx, va, post, SHIPPED.body_radius) >= need
