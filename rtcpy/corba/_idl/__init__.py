"""Python stubs of rtcpy_idl' IDL (``IIS``, the obstacle types of ``RTC``, ``LRFInfo``), generated with omniidl
when first asked for (`rtcpy.corba.stubs.ours`); the source tree holds none."""
