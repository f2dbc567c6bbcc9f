# The avoid demo split over two processes, the control side: path following, the monitor and both
# reactions. The connections to the sensor side (sensor.yaml) name its ports as sensor/<instance>.<port>
# (bound there as sensor/<instance>.rtc); they are made over corba_cdr when both sides are registered, and
# made again if the sensor process restarts.
name: avoid_control
corba: {nameservers: ['127.0.0.1:2809'], endpoint: 127.0.0.1, naming_format: 'control/%n.rtc'}
contexts:
  main: {type: periodic, rate: 40}
components:
  ObstacleMonitor0:
    type: ObstacleMonitor
    config: {body_radius: 0.3, acceleration: 0.5, space: 0.3, interval_length: 0.3, waittime: 5.0,
             obstacle_timeout: 0.5}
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
    config: {world: ../../configs/worlds/default.yaml, cruise_speed: 0.4}
connections:
  - {from: sensor/Urg_to_Obstacles0.obstacle, to: ObstacleMonitor0.obstacles, properties: {buffer_length: 1}}
  - {from: sensor/Simulator0.pose, to: PathFollower0.pose, properties: {buffer_length: 1}}
  - {from: PathFollower0.vel, to: ObstacleMonitor0.in_vel, properties: {buffer_length: 1}}
  - {from: ObstacleMonitor0.out_vel_stp, to: CollisionDetection0.in_vel, properties: {buffer_length: 1}}
  - {from: ObstacleMonitor0.obstacles_stp, to: CollisionDetection0.obstacles, properties: {buffer_length: 1}}
  - {from: ObstacleMonitor0.out_vel_avd, to: ObstacleAvoidance0.in_vel, properties: {buffer_length: 1}}
  - {from: ObstacleMonitor0.obstacles_avd, to: ObstacleAvoidance0.obstacles, properties: {buffer_length: 1}}
  - {from: CollisionDetection0.out_vel, to: sensor/Simulator0.vel, properties: {buffer_length: 1}}
  - {from: ObstacleAvoidance0.out_vel, to: sensor/Simulator0.vel, properties: {buffer_length: 1}}
  - {from: ObstacleMonitor0.state, to: sensor/Simulator0.state}
