"""Recording, inspecting and replaying runs as MCAP files (`rtcpy record`, `rtcpy run --record`, `rtcpy info`,
`rtcpy play`).

A recorder is a front end of the system service, as rosbag2's is of ROS 2's graph: it subscribes to the
OutPorts it records (`SystemService.subscribe`), never reaches into a component, and writes a file that carries
its own schemas (`omgidl` IDL text, `cdr` messages), so any MCAP reader decodes it without rtcpy.

This package needs the `record` extra (`pip install rtcpy[record]`: the `mcap` library); the core never imports it.
"""
