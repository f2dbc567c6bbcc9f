#!/usr/bin/env python
# -*- coding: utf-8 -*-
# -*- Python -*-

"""
 @file Urg_to_Obstacles.py
 @brief obstacle detection: URG ranges -> obstacle circles in the robot frame
 @date  2011/02/14

 The algorithm is the project's pure function rtcpy_components.urg_to_obstacles.scan_to_obstacles, called as a
 library; this file is the OpenRTM shell (ports, configuration, callbacks, data conversion).
"""
import math
import sys
import time
sys.path.append(".")

# Import RTM module
import RTC
import OpenRTM_aist

# Import Service stub modules
import _GlobalIDL

import numpy

from rtcpy_components.urg_to_obstacles import scan_to_obstacles

# This module's spesification
# <rtc-template block="module_spec">
urg_to_obstacles_spec = ["implementation_id", "Urg_to_Obstacles",
                         "type_name",         "Urg_to_Obstacles",
                         "description",       "URG range data to obstacle circles",
                         "version",           "1.0.0",
                         "vendor",            "MobileIntelligence2011",
                         "category",          "Perception",
                         "activity_type",     "PERIODIC",
                         "max_instance",      "1",
                         "language",          "Python",
                         "lang_type",         "SCRIPT",
                         "conf.default.obstacle_max_radius", "0.05",
                         "conf.default.max_dist", "3.0",
                         "conf.default.urg_res", "0.25",
                         "conf.default.urg_anglefront", "540",
                         "conf.default.urg_anglemin", "0",
                         "conf.default.urg_pos_x", "0.0",
                         "conf.default.urg_pos_y", "0.0",
                         "conf.default.urg_pos_theta", "0.0",
                         "conf.__constraints__.obstacle_max_radius", "0<x<=1",
                         "conf.__constraints__.max_dist", "0<x<=60",
                         "conf.__constraints__.urg_res", "0<x<=10",
                         "conf.__constraints__.urg_anglefront", "0<=x<=10000",
                         "conf.__constraints__.urg_anglemin", "0<=x<=10000",
                         ""]
# </rtc-template>


class Urg_to_Obstacles(OpenRTM_aist.DataFlowComponentBase):
    def __init__(self, manager):
        OpenRTM_aist.DataFlowComponentBase.__init__(self, manager)

        self._d_urg = RTC.TimedLongSeq(RTC.Time(0, 0), [])
        self._urgIn = OpenRTM_aist.InPort("urg", self._d_urg)
        self._d_obstacle = RTC.TimedObstacles(RTC.Time(0, 0), [])
        self._obstacleOut = OpenRTM_aist.OutPort("obstacle", self._d_obstacle)

        self._LRFPort = OpenRTM_aist.CorbaPort("LRF")
        self._lrf = OpenRTM_aist.CorbaConsumer(interfaceType=_GlobalIDL.LRFInfo)

        # initialize of configuration-data.
        # <rtc-template block="init_conf_param">
        self._obstacle_max_radius = [0.05]
        self._max_dist = [3.0]
        self._urg_res = [0.25]
        self._urg_anglefront = [540]
        self._urg_anglemin = [0]
        self._urg_pos_x = [0.0]
        self._urg_pos_y = [0.0]
        self._urg_pos_theta = [0.0]
        # </rtc-template>
        self._geometry = None

    def onInitialize(self):
        # Bind variables and configuration variable
        self.bindParameter("obstacle_max_radius", self._obstacle_max_radius, "0.05")
        self.bindParameter("max_dist", self._max_dist, "3.0")
        self.bindParameter("urg_res", self._urg_res, "0.25")
        self.bindParameter("urg_anglefront", self._urg_anglefront, "540")
        self.bindParameter("urg_anglemin", self._urg_anglemin, "0")
        self.bindParameter("urg_pos_x", self._urg_pos_x, "0.0")
        self.bindParameter("urg_pos_y", self._urg_pos_y, "0.0")
        self.bindParameter("urg_pos_theta", self._urg_pos_theta, "0.0")

        self.addInPort("urg", self._urgIn)
        self.addOutPort("obstacle", self._obstacleOut)

        # Set service consumers to Ports
        self._LRFPort.registerConsumer("LRF", "LRFInfo", self._lrf)
        self.addPort(self._LRFPort)
        return RTC.RTC_OK

    def onActivated(self, ec_id):
        self._geometry = None
        return RTC.RTC_OK

    def onExecute(self, ec_id):
        scan = None
        while self._urgIn.isNew():
            scan = self._urgIn.read()
        if scan is None:
            return RTC.RTC_OK

        params = {"obstacle_max_radius": self._obstacle_max_radius[0],
                  "max_dist": self._max_dist[0],
                  "urg_res": self._urg_res[0],
                  "urg_anglefront": self._urg_anglefront[0],
                  "urg_anglemin": self._urg_anglemin[0],
                  "urg_pos_x": self._urg_pos_x[0],
                  "urg_pos_y": self._urg_pos_y[0],
                  "urg_pos_theta": self._urg_pos_theta[0]}
        if self._lrf._ptr() is not None:
            params.update(self._sensor_geometry(len(scan.data)))

        circles = scan_to_obstacles(numpy.array(scan.data), **params)
        self._d_obstacle.tm = scan.tm
        self._d_obstacle.obstacles = [RTC.TimedObstacle(x, y, r, RTC.Time(scan.tm.sec, scan.tm.nsec))
                                      for x, y, r in circles.tolist()]
        self._obstacleOut.write()
        return RTC.RTC_OK

    def _sensor_geometry(self, length):
        """With the LRF service connected, the step geometry comes from the sensor (asked again when the
        scan length changes)."""
        if self._geometry is None or self._geometry[0] != length:
            try:
                offset = self._lrf._ptr().getOffsetFOV()
                res = self._lrf._ptr().getResolution()
            except Exception:
                return {}  # no PP yet: the configuration stands
            res_deg = math.degrees(res)
            first = int(round((math.degrees(offset) - 90.0) / res_deg))
            self._geometry = (length, {"urg_res": res_deg, "urg_anglefront": 0, "urg_anglemin": first})
            print("Urg_to_Obstacles: scan geometry from LRF: %d points, first at %d steps" % (length, first))
        return self._geometry[1]


def Urg_to_ObstaclesInit(manager):
    profile = OpenRTM_aist.Properties(defaults_str=urg_to_obstacles_spec)
    manager.registerFactory(profile, Urg_to_Obstacles, OpenRTM_aist.Delete)


def MyModuleInit(manager):
    Urg_to_ObstaclesInit(manager)
    comp = manager.createComponent("Urg_to_Obstacles")


def main():
    mgr = OpenRTM_aist.Manager.init(sys.argv)
    mgr.setModuleInitProc(MyModuleInit)
    mgr.activateManager()
    mgr.runManager()


if __name__ == "__main__":
    main()
