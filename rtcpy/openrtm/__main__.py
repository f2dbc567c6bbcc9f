"""`python -m rtcpy.openrtm import|export|cryo ...` (and every other rtcpy verb); see cli.py."""

import sys

from .cli import main

sys.exit(main())
