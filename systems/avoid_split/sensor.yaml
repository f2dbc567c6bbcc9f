# The avoid demo (systems/avoid.yaml) split over two processes, the sensor side: the simulated robot, its URG
# and the scan → obstacles conversion. Its instances are bound as sensor/<instance>.rtc on the naming service;
# the control side (control.yaml) connects to them. Start a name server first (`rtcpy nameserver`), then both
# files, in either order: a cross-process connection is made as soon as both ends are registered.
#   rtcpy nameserver &  rtcpy run systems/avoid_split/sensor.yaml &  rtcpy run systems/avoid_split/control.yaml
# On two machines: corba.endpoint (and nameservers) set to addresses the other machine reaches, e.g.
#   copy the file and write `endpoint: 10.0.0.1` there (CORBA has no authentication: a private network only).
name: avoid_sensor
corba: {nameservers: ['127.0.0.1:2809'], endpoint: 127.0.0.1, naming_format: 'sensor/%n.rtc'}
contexts:
  main: {type: periodic, rate: 40}
components:
  Simulator0:
    type: Simulator
    config: {world: ../../configs/worlds/default.yaml, urg_device: '${RTCPY_RUNTIME_DIR}/urg0',
             max_acceleration: 1.0, max_turn_acceleration: 3.0}
  LRFCapture_URG0:
    type: LRFCapture_URG
    config_file: ../../configs/config_lrf.conf
    active_set: mode0
    config: {device_port: '${RTCPY_RUNTIME_DIR}/urg0'}
  Urg_to_Obstacles0:
    type: Urg_to_Obstacles
    config: {obstacle_max_radius: 0.05, max_dist: 3.0}
connections:
  - {from: LRFCapture_URG0.RangeData, to: Urg_to_Obstacles0.urg, properties: {subscription: flush, buffer_length: 1}}
