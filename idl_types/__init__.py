"""Data and service types of rtcpy and its components, by IDL module.

``rtcpy_idl.RTC`` and ``rtcpy_idl.IIS`` are the IDL modules (``RTC::TimedLongSeq`` is ``RTC.TimedLongSeq``);
the `.idl` sources written for this project are in ``idl_types/idl/``.
"""

from . import iis as IIS
from . import rtc as RTC
from .lrf import LRFInfo, LRFNotReadyError

__all__ = ["IIS", "RTC", "LRFInfo", "LRFNotReadyError"]
