# tests/corba/test_avoid_split.py's world: a short run that still needs an avoidance. A small box stays on the
# path (STOP → WAITING → AVOID → RUNNING) and the goal is just beyond it: about 10 s to the goal with
# ObstacleMonitor's waittime at 1 s (the open field took about 21 s and avoided nothing).
robot: {start: [0.0, 0.0, 0.0], radius: 0.25}
waypoints: [[2.4, 0.0]]
boxes:
  - {center: [1.2, 0.1], size: [0.2, 0.3], yaw: 0.0}
