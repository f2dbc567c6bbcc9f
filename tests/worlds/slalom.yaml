# A slalom of posts beside the path: the robot passes between them.
robot: {start: [0.0, 0.0, 0.0], radius: 0.25}
waypoints: [[2.0, 0.6], [4.0, -0.6], [6.0, 0.6], [8.0, 0.0]]
circles:
  - {center: [2.0, -0.6], radius: 0.15}
  - {center: [4.0, 0.6], radius: 0.15}
  - {center: [6.0, -0.6], radius: 0.15}
