"""The components of rtcpy's obstacle-avoidance stack (faithful ports of the 2011 module set) and the parts
of its simulated world. Each module is one component: ports and configuration at the top, the algorithm in
pure functions below it."""
