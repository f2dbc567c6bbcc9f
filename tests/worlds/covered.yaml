# The URG is covered (every step answers an error code) while a box stands on the path 1.5 m ahead: the robot
# must stop (no obstacle list is published from a blind scan, so obstacle_timeout stops it) and not touch it.
robot: {start: [0.0, 0.0, 0.0], radius: 0.25}
waypoints: [[8.0, 0.0]]
walls:
  - [-1.0, -1.6, 9.0, -1.6]
  - [-1.0, 1.6, 9.0, 1.6]
boxes:
  - {center: [4.0, 0.0], size: [0.5, 0.8], yaw: 0.0}
faults:
  - {t: 6.0, duration: 100.0, type: cover}
