# The obstacle-avoidance system of seed figure 2-1, on a simulated robot.
#   Simulator0 ──pose──▶ PathFollower0 ──vel──▶ ObstacleMonitor0 ─stp─▶ CollisionDetection0 ─┐
#   Simulator0's URG ═SCIP over a pty═▶ LRFCapture_URG0 ─▶ Urg_to_Obstacles0 ─▶ ObstacleMonitor0    ├─▶ Simulator0.vel
#                                                         ObstacleMonitor0 ─avd─▶ ObstacleAvoidance0 ┘
# A real robot: systems/avoid_real.yaml (no simulator; --set LRFCapture_URG0.device_port=auto).
name: avoid
contexts:
  main: {type: periodic, rate: 40}     # seed 3.1.3: LRFCapture_URG runs at 40 Hz; all of them here do
components:
  Simulator0:
    type: Simulator
    config: {world: ../configs/worlds/default.yaml, urg_device: '${RTCPY_RUNTIME_DIR}/urg0',
             max_acceleration: 1.0, max_turn_acceleration: 3.0}
  LRFCapture_URG0:
    type: LRFCapture_URG
    config_file: ../configs/config_lrf.conf
    active_set: mode0
    config: {device_port: '${RTCPY_RUNTIME_DIR}/urg0'}   # the Simulator's URG, per user and per system
  Urg_to_Obstacles0:
    type: Urg_to_Obstacles
    config: {obstacle_max_radius: 0.05, max_dist: 3.0}
  ObstacleMonitor0:
    type: ObstacleMonitor
    # body_radius: robot radius 0.25 + 0.05 margin; acceleration below the drive's 1.0 m/s²
    # keep_clear: an arc passing 0.15 m or closer beside the body counts as blocked (extension; 0 is the seed's rule)
    config: {body_radius: 0.3, acceleration: 0.5, space: 0.3, interval_length: 0.3, waittime: 5.0,
             obstacle_timeout: 0.5, keep_clear: 0.15}
  CollisionDetection0:
    type: CollisionDetection
    config: {body_radius: 0.3, acceleration: 0.5, space: 0.3, interval_length: 0.3}
  ObstacleAvoidance0:
    type: ObstacleAvoidance
    config: {body_radius: 0.3, acceleration: 0.5, space: 0.15, interval_length: 0.3,
             speed_weight: 0.3, turn_weight: 0.3, length_weight: 0.3,
             max_speed: 0.4, max_turn_rate: 1.0, turn_acceleration: 3.0}
  PathFollower0:
    type: PathFollower
    config: {world: ../configs/worlds/default.yaml, cruise_speed: 0.4}
connections:
  - {from: LRFCapture_URG0.RangeData, to: Urg_to_Obstacles0.urg, properties: {subscription: flush, buffer_length: 1}}
  - {from: Urg_to_Obstacles0.obstacle, to: ObstacleMonitor0.obstacles, properties: {buffer_length: 1}}
  - {from: Simulator0.pose, to: PathFollower0.pose, properties: {buffer_length: 1}}
  - {from: PathFollower0.vel, to: ObstacleMonitor0.in_vel, properties: {buffer_length: 1}}
  - {from: ObstacleMonitor0.out_vel_stp, to: CollisionDetection0.in_vel, properties: {buffer_length: 1}}
  - {from: ObstacleMonitor0.obstacles_stp, to: CollisionDetection0.obstacles, properties: {buffer_length: 1}}
  - {from: ObstacleMonitor0.out_vel_avd, to: ObstacleAvoidance0.in_vel, properties: {buffer_length: 1}}
  - {from: ObstacleMonitor0.obstacles_avd, to: ObstacleAvoidance0.obstacles, properties: {buffer_length: 1}}
  # fan-in: whichever side is selected drives the robot
  - {from: CollisionDetection0.out_vel, to: Simulator0.vel, properties: {buffer_length: 1}}
  - {from: ObstacleAvoidance0.out_vel, to: Simulator0.vel, properties: {buffer_length: 1}}
  - {from: ObstacleMonitor0.state, to: Simulator0.state}
services:
  - {provider: LRFCapture_URG0.LRF, consumer: Urg_to_Obstacles0.LRF}
# the sensor before its reader; execution follows the file order within the context
activation_order: [Simulator0, LRFCapture_URG0, Urg_to_Obstacles0, ObstacleMonitor0, CollisionDetection0,
                   ObstacleAvoidance0, PathFollower0]
