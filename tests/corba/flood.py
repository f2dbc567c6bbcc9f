"""A plain omniORB client that puts as fast as it can (``python -m tests.corba.flood IOR N``): no rtcpy inside.

It narrows the IOR to ``OpenRTM::InPortCdr`` (rtctree-aist's stubs, as an OpenRTM peer), puts `N` little-endian
``RTC::TimedLong`` bodies back to back (``data`` = 0, 1, ...; each marshalled by ``omniORB.cdrMarshal``) and
prints one JSON line: how many puts were answered with each PortStatus."""

from __future__ import annotations

import json
import sys
from collections import Counter


def main(argv: list[str]) -> int:
    import omniORB
    from omniORB import CORBA
    from rtctree.rtc import RTC, OpenRTM

    ior, n = argv[0], int(argv[1])
    orb = CORBA.ORB_init(["flood", "-ORBclientCallTimeOutPeriod", "5000"], CORBA.ORB_ID)
    sink = orb.string_to_object(ior)._narrow(OpenRTM.InPortCdr)
    tc = omniORB.findTypeCode(RTC.TimedLong._NP_RepositoryId)
    answers: Counter[str] = Counter()
    for i in range(n):
        answers[str(sink.put(omniORB.cdrMarshal(tc, RTC.TimedLong(RTC.Time(1, 2), i), True)))] += 1
    print(json.dumps(dict(answers)), flush=True)
    orb.destroy()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
