"""The live view: one local page (127.0.0.1 only, no CDN) served by `rtcpy run --view`, a front end of the
system service like the control socket (`server.py`)."""
