# The default world of systems/avoid.yaml: a corridor 3.2 m wide. A person crosses in front of the robot and
# walks away (STOP → WAITING → RUNNING); then a box stays on the path (STOP → WAITING → after waittime AVOID →
# RUNNING); the goal is beyond the box.
robot: {start: [0.0, 0.0, 0.0], radius: 0.25}
waypoints: [[12.0, 0.0]]
walls:
  - [-1.0, -1.6, 14.0, -1.6]
  - [-1.0, 1.6, 14.0, 1.6]
  - [-1.0, -1.6, -1.0, 1.6]
  - [14.0, -1.6, 14.0, 1.6]
boxes:
  - {center: [8.0, 0.45], size: [0.5, 0.8], yaw: 0.0}
movers:
  # crosses the corridor at x = 3 m from right to left, then stands by the left wall
  - {radius: 0.25, path: [[3.0, -1.3], [3.0, 1.3]], speed: 0.5, start_time: 4.0}
