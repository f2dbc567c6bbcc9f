# The URG is unplugged for 2 s in mid-run: the robot must stop (obstacle_timeout), then go on after replug.
robot: {start: [0.0, 0.0, 0.0], radius: 0.25}
waypoints: [[8.0, 0.0]]
walls:
  - [-1.0, -1.6, 9.0, -1.6]
  - [-1.0, 1.6, 9.0, 1.6]
faults:
  - {t: 6.0, duration: 2.0, type: unplug}
