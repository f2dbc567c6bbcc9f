#!/usr/bin/env python
# -*- coding: utf-8 -*-
# -*- Python -*-

"""
 @file LRFCapture_URG.py
 @brief LRF capture component: range data of a Hokuyo URG over SCIP 2.0
 @date  2011/02/14

 Written the way an OpenRTM-aist-Python 1.0 user wrote it in 2011 (rtc-template layout, pyserial, the
 sensor polled from onExecute). The SCIP framing and the angle -> step mapping are the project's pure
 functions (rtcpy_components.hokuyo.scip, rtcpy_components.lrf_capture_urg.steps_for_angles), used as a library.
"""
import glob
import sys
import time
sys.path.append(".")

# Import RTM module
import RTC
import OpenRTM_aist

# Import Service implementation class
import _GlobalIDL
import _GlobalIDL__POA

import serial

from rtcpy_components.hokuyo import scip
from rtcpy_components.lrf_capture_urg import steps_for_angles

# This module's spesification
# <rtc-template block="module_spec">
lrfcapture_urg_spec = ["implementation_id", "LRFCapture_URG",
                       "type_name",         "LRFCapture_URG",
                       "description",       "LRF capture component (Hokuyo URG, SCIP 2.0)",
                       "version",           "1.0.0",
                       "vendor",            "MobileIntelligence2011",
                       "category",          "Sensor",
                       "activity_type",     "PERIODIC",
                       "max_instance",      "1",
                       "language",          "Python",
                       "lang_type",         "SCRIPT",
                       "conf.default.device_port", "auto",
                       "conf.default.start_deg", "-90",
                       "conf.default.end_deg", "270",
                       "conf.__widget__.device_port", "text",
                       "conf.__widget__.start_deg", "text",
                       "conf.__widget__.end_deg", "text",
                       "conf.__constraints__.start_deg", "-180<=x<=360",
                       "conf.__constraints__.end_deg", "-180<=x<=360",
                       ""]
# </rtc-template>

ANSWER_TIMEOUT = 1.0  # [s]


class LRFInfo_i(_GlobalIDL__POA.LRFInfo):
    """LRFInfo servant: what the published scans cover."""

    def __init__(self, comp):
        self._comp = comp

    def _steps(self):
        if self._comp._steps is None:
            raise RuntimeError("no sensor parameters yet (PP has not succeeded)")
        return self._comp._steps

    def getTotalScanPoints(self):
        return self._steps().total

    def getResolution(self):
        return self._steps().resolution

    def getOffsetFOV(self):
        return self._steps().offset


class LRFCapture_URG(OpenRTM_aist.DataFlowComponentBase):
    def __init__(self, manager):
        OpenRTM_aist.DataFlowComponentBase.__init__(self, manager)

        self._d_RangeData = RTC.TimedLongSeq(RTC.Time(0, 0), [])
        self._RangeDataOut = OpenRTM_aist.OutPort("RangeData", self._d_RangeData)

        self._LRFPort = OpenRTM_aist.CorbaPort("LRF")
        self._lrf = LRFInfo_i(self)

        # initialize of configuration-data.
        # <rtc-template block="init_conf_param">
        self._device_port = ["auto"]
        self._start_deg = [-90.0]
        self._end_deg = [270.0]
        # </rtc-template>

        self._serial = None
        self._reader = None
        self._params = None
        self._steps = None
        self._programmed = None
        self._scan = None

    def onInitialize(self):
        # Bind variables and configuration variable
        self.bindParameter("device_port", self._device_port, "auto")
        self.bindParameter("start_deg", self._start_deg, "-90")
        self.bindParameter("end_deg", self._end_deg, "270")

        # Set OutPort buffers
        self.addOutPort("RangeData", self._RangeDataOut)

        # Set service provider to Ports
        self._LRFPort.registerProvider("LRF", "LRFInfo", self._lrf)
        self.addPort(self._LRFPort)
        return RTC.RTC_OK

    def onActivated(self, ec_id):
        for port in self._candidates():
            try:
                self._serial = serial.Serial(port, 115200, timeout=0)
            except (serial.SerialException, OSError):
                continue
            self._reader = scip.FrameReader()
            try:
                if self._device_port[0] == "auto":
                    info = scip.parse_info(self._command(b"VV"))
                    if "URG" not in info.get("PROD", ""):
                        raise scip.ScipError("not a URG")
                self._program()
            except (scip.ScipError, OSError, serial.SerialException) as e:
                print("LRFCapture_URG: %s: %s" % (port, e))
                self._serial.close()
                self._serial = None
                continue
            print("LRFCapture_URG: URG on %s" % port)
            return RTC.RTC_OK
        print("LRFCapture_URG: no URG found")
        return RTC.RTC_ERROR

    def onDeactivated(self, ec_id):
        if self._serial is not None:
            self._serial.write(b"QT\n")
            self._serial.close()
            self._serial = None
        return RTC.RTC_OK

    def onExecute(self, ec_id):
        if (self._start_deg[0], self._end_deg[0]) != self._programmed:
            self._program()  # the configuration set changed: re-program the sensor
        data = self._serial.read(self._serial.inWaiting() or 1)
        self._reader.feed(data)
        for item in self._reader.frames():
            if isinstance(item, scip.ScipError):
                continue
            if item.command == "MD" and item.status == "99":
                try:
                    scan = scip.parse_scan(item)
                except scip.ScipError:
                    continue
                if scan.start == self._steps.start and scan.end == self._steps.end:
                    self._scan = scan
        if self._scan is not None:
            self._d_RangeData.data = self._scan.ranges.tolist()
            OpenRTM_aist.setTimestamp(self._d_RangeData)
            self._RangeDataOut.write()
            self._scan = None
        return RTC.RTC_OK

    # -- helpers -----------------------------------------------------------------------------------------
    def _candidates(self):
        if self._device_port[0] != "auto":
            return [self._device_port[0]]
        found = []
        for pattern in ("/dev/ttyACM*", "/dev/ttyUSB*", "/dev/serial/by-id/*Hokuyo*"):
            found += sorted(glob.glob(pattern))
        return found

    def _command(self, command):
        """Send a command and wait for its answer (scans arriving meanwhile are passed over)."""
        self._serial.write(command + b"\n")
        for _ in range(int(ANSWER_TIMEOUT / 0.001)):
            self._reader.feed(self._serial.read(self._serial.inWaiting() or 1))
            for item in self._reader.frames():
                if not isinstance(item, scip.ScipError) and item.echo.encode() == command:
                    return item
            time.sleep(0.001)
        raise scip.ScipError("no answer to %s" % command.decode())

    def _program(self):
        self._command(b"QT")
        self._params = scip.parse_params(self._command(b"PP"))
        self._steps = steps_for_angles(self._params, self._start_deg[0], self._end_deg[0])
        md = scip.scan_command("MD", self._steps.start, self._steps.end).rstrip(b"\n")
        self._command(md).raise_for_status()
        self._programmed = (self._start_deg[0], self._end_deg[0])


def LRFCapture_URGInit(manager):
    profile = OpenRTM_aist.Properties(defaults_str=lrfcapture_urg_spec)
    manager.registerFactory(profile, LRFCapture_URG, OpenRTM_aist.Delete)


def MyModuleInit(manager):
    LRFCapture_URGInit(manager)
    # Create a component
    comp = manager.createComponent("LRFCapture_URG")


def main():
    mgr = OpenRTM_aist.Manager.init(sys.argv)
    mgr.setModuleInitProc(MyModuleInit)
    mgr.activateManager()
    mgr.runManager()


if __name__ == "__main__":
    main()
