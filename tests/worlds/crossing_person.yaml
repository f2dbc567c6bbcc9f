# A person crosses in front and walks away: STOP → WAITING → RUNNING, no AVOID.
robot: {start: [0.0, 0.0, 0.0], radius: 0.25}
waypoints: [[7.0, 0.0]]
movers:
  - {radius: 0.25, path: [[3.5, -2.0], [3.5, 2.5]], speed: 0.5, start_time: 2.0}
