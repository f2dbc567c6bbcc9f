# The obstacle-avoidance stack on a real robot: a Hokuyo URG on USB (device_port auto probes
# /dev/ttyACM*, /dev/ttyUSB*, /dev/serial/by-id/*Hokuyo*; or give a path, or tcp://192.168.0.10:10940).
# With no URG found, LRFCapture_URG0 goes to ERROR with one log line listing the ports tried (ObstacleMonitor
# then receives no obstacles and commands zero velocity); plug the URG in and search again without restarting:
#   rtcpy reset LRFCapture_URG0 && rtcpy act LRFCapture_URG0
# A URG unplugged while running is searched for by itself (LRFCapture_URG0 stays ACTIVE, publishing nothing).
# Add your own path planner (its IIS::TimedVelocity2D output → ObstacleMonitor0.in_vel) and your drive (its
# velocity input ← CollisionDetection0.out_vel and ObstacleAvoidance0.out_vel, fan-in): any type registered
# under the `rtcpy.components` entry-point group, or `package.module:Class`.
name: avoid_real
contexts:
  main: {type: periodic, rate: 40}
components:
  LRFCapture_URG0:
    type: LRFCapture_URG
    config_file: ../configs/config_lrf.conf
    active_set: mode0
  Urg_to_Obstacles0:
    type: Urg_to_Obstacles
    config: {urg_pos_x: 0.0, urg_pos_y: 0.0, urg_pos_theta: 0.0}   # where the URG sits on your robot
  ObstacleMonitor0:
    type: ObstacleMonitor
    config: {body_radius: 0.3, acceleration: 0.5, space: 0.3}
  CollisionDetection0:
    type: CollisionDetection
    config: {body_radius: 0.3, acceleration: 0.5, space: 0.3}
  ObstacleAvoidance0:
    type: ObstacleAvoidance
    config: {body_radius: 0.3, acceleration: 0.5, space: 0.15, max_speed: 0.4}
connections:
  - {from: LRFCapture_URG0.RangeData, to: Urg_to_Obstacles0.urg, properties: {buffer_length: 1}}
  - {from: Urg_to_Obstacles0.obstacle, to: ObstacleMonitor0.obstacles, properties: {buffer_length: 1}}
  - {from: ObstacleMonitor0.out_vel_stp, to: CollisionDetection0.in_vel, properties: {buffer_length: 1}}
  - {from: ObstacleMonitor0.obstacles_stp, to: CollisionDetection0.obstacles, properties: {buffer_length: 1}}
  - {from: ObstacleMonitor0.out_vel_avd, to: ObstacleAvoidance0.in_vel, properties: {buffer_length: 1}}
  - {from: ObstacleMonitor0.obstacles_avd, to: ObstacleAvoidance0.obstacles, properties: {buffer_length: 1}}
services:
  - {provider: LRFCapture_URG0.LRF, consumer: Urg_to_Obstacles0.LRF}
activation_order: [LRFCapture_URG0, Urg_to_Obstacles0, ObstacleMonitor0, CollisionDetection0, ObstacleAvoidance0]
