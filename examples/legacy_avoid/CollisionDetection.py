#!/usr/bin/env python
# -*- coding: utf-8 -*-
# -*- Python -*-

"""
 @file CollisionDetection.py
 @brief collision detection: slow down so the robot can always stop in time
 @date  2011/02/14

 The algorithm is the project's rtcpy_components.collision_detection.limit_velocity, used as a library; this
 file is the OpenRTM shell (ports, configuration, callbacks, data conversion).
"""
import sys
import time
sys.path.append(".")

# Import RTM module
import RTC
import IIS
import OpenRTM_aist

import numpy

from rtcpy_components.collision_detection import limit_velocity

# This module's spesification
# <rtc-template block="module_spec">
collisiondetection_spec = ["implementation_id", "CollisionDetection",
                           "type_name",         "CollisionDetection",
                           "description",       "collision detection",
                           "version",           "1.0.0",
                           "vendor",            "MobileIntelligence2011",
                           "category",          "Navigation",
                           "activity_type",     "PERIODIC",
                           "max_instance",      "1",
                           "language",          "Python",
                           "lang_type",         "SCRIPT",
                           "conf.default.body_radius", "0.5",
                           "conf.default.acceleration", "0.1",
                           "conf.default.space", "0.5",
                           "conf.default.interval_length", "0.3",
                           "conf.__constraints__.body_radius", "0<x<=5",
                           "conf.__constraints__.acceleration", "0<x<=10",
                           "conf.__constraints__.space", "0<=x<=10",
                           "conf.__constraints__.interval_length", "0<=x<=10",
                           ""]
# </rtc-template>


class CollisionDetection(OpenRTM_aist.DataFlowComponentBase):
    def __init__(self, manager):
        OpenRTM_aist.DataFlowComponentBase.__init__(self, manager)

        self._d_in_vel = IIS.TimedVelocity2D(RTC.Time(0, 0), [], RTC.Velocity2D(0.0, 0.0, 0.0), [])
        self._in_velIn = OpenRTM_aist.InPort("in_vel", self._d_in_vel)
        self._d_obstacles = RTC.TimedObstacles(RTC.Time(0, 0), [])
        self._obstaclesIn = OpenRTM_aist.InPort("obstacles", self._d_obstacles)
        self._d_out_vel = IIS.TimedVelocity2D(RTC.Time(0, 0), [], RTC.Velocity2D(0.0, 0.0, 0.0), [])
        self._out_velOut = OpenRTM_aist.OutPort("out_vel", self._d_out_vel)

        # initialize of configuration-data.
        # <rtc-template block="init_conf_param">
        self._body_radius = [0.5]
        self._acceleration = [0.1]
        self._space = [0.5]
        self._interval_length = [0.3]
        # </rtc-template>

    def onInitialize(self):
        # Bind variables and configuration variable
        self.bindParameter("body_radius", self._body_radius, "0.5")
        self.bindParameter("acceleration", self._acceleration, "0.1")
        self.bindParameter("space", self._space, "0.5")
        self.bindParameter("interval_length", self._interval_length, "0.3")

        self.addInPort("in_vel", self._in_velIn)
        self.addInPort("obstacles", self._obstaclesIn)
        self.addOutPort("out_vel", self._out_velOut)
        return RTC.RTC_OK

    def onActivated(self, ec_id):
        self._obstacles = None
        return RTC.RTC_OK

    def onExecute(self, ec_id):
        latest = None
        while self._obstaclesIn.isNew():
            latest = self._obstaclesIn.read()
        if latest is not None:
            if latest.obstacles:
                self._obstacles = numpy.array([[o.x, o.y, o.r] for o in latest.obstacles])
            else:
                self._obstacles = numpy.zeros((0, 3))

        cmd = None
        while self._in_velIn.isNew():
            cmd = self._in_velIn.read()
        if cmd is None:
            return RTC.RTC_OK

        if self._obstacles is None:
            vx, va = 0.0, 0.0  # nothing is known of the path yet
        else:
            vx, va = limit_velocity(cmd.data.vx, cmd.data.va, self._obstacles,
                                    body_radius=self._body_radius[0], acceleration=self._acceleration[0],
                                    space=self._space[0], interval_length=self._interval_length[0])
        self._d_out_vel.tm = cmd.tm
        self._d_out_vel.id = cmd.id
        self._d_out_vel.data = RTC.Velocity2D(vx, 0.0, va)
        self._d_out_vel.error = cmd.error
        self._out_velOut.write()
        return RTC.RTC_OK


def CollisionDetectionInit(manager):
    profile = OpenRTM_aist.Properties(defaults_str=collisiondetection_spec)
    manager.registerFactory(profile, CollisionDetection, OpenRTM_aist.Delete)


def MyModuleInit(manager):
    CollisionDetectionInit(manager)
    comp = manager.createComponent("CollisionDetection")


def main():
    mgr = OpenRTM_aist.Manager.init(sys.argv)
    mgr.setModuleInitProc(MyModuleInit)
    mgr.activateManager()
    mgr.runManager()


if __name__ == "__main__":
    main()
