# Nothing in the way: NO_OBSTACLE / RUNNING to the goal.
robot: {start: [0.0, 0.0, 0.0], radius: 0.25}
waypoints: [[3.0, 2.0], [6.0, 0.0]]
