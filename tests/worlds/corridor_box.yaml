# A corridor with a box that stays: STOP → WAITING → AVOID → RUNNING.
robot: {start: [0.0, 0.0, 0.0], radius: 0.25}
waypoints: [[9.0, 0.0]]
walls:
  - [-1.0, -1.6, 10.0, -1.6]
  - [-1.0, 1.6, 10.0, 1.6]
boxes:
  - {center: [4.0, 0.45], size: [0.5, 0.8], yaw: 0.0}
