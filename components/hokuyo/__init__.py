"""Hokuyo URG support: the SCIP 2.0 protocol (`scip`), byte-stream transports (`transport`) and a simulated
sensor (`simulated`). Nothing here depends on the rtcpy runtime."""
