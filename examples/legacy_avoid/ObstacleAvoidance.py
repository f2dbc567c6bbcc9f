#!/usr/bin/env python
# -*- coding: utf-8 -*-
# -*- Python -*-

"""
 @file ObstacleAvoidance.py
 @brief obstacle avoidance: a velocity that avoids the obstacles, close to the commanded one
 @date  2011/02/14

 The dynamic-window search is the project's rtcpy_components.obstacle_avoidance.choose_velocity, used as a
 library; this file is the OpenRTM shell (ports, configuration, callbacks, data conversion).
"""
import sys
import time
sys.path.append(".")

# Import RTM module
import RTC
import IIS
import OpenRTM_aist

import numpy

from rtcpy_components.obstacle_avoidance import RESUME_AFTER, choose_velocity

# This module's spesification
# <rtc-template block="module_spec">
obstacleavoidance_spec = ["implementation_id", "ObstacleAvoidance",
                          "type_name",         "ObstacleAvoidance",
                          "description",       "obstacle avoidance",
                          "version",           "1.0.0",
                          "vendor",            "MobileIntelligence2011",
                          "category",          "Navigation",
                          "activity_type",     "PERIODIC",
                          "max_instance",      "1",
                          "language",          "Python",
                          "lang_type",         "SCRIPT",
                          "conf.default.body_radius", "0.1",
                          "conf.default.speed_weight", "0.3",
                          "conf.default.turn_weight", "0.3",
                          "conf.default.length_weight", "0.3",
                          "conf.default.interval_length", "0.3",
                          "conf.default.space", "0.5",
                          "conf.default.acceleration", "0.1",
                          "conf.default.max_speed", "0.5",
                          "conf.default.max_turn_rate", "1.0",
                          "conf.default.turn_acceleration", "1.0",
                          "conf.default.predict_time", "3.0",
                          "conf.default.speed_samples", "20",
                          "conf.default.turn_samples", "20",
                          "conf.__constraints__.body_radius", "0<x<=5",
                          "conf.__constraints__.speed_weight", "0<=x<=10",
                          "conf.__constraints__.turn_weight", "0<=x<=10",
                          "conf.__constraints__.length_weight", "0<=x<=10",
                          "conf.__constraints__.space", "0<=x<=10",
                          "conf.__constraints__.acceleration", "0<x<=10",
                          "conf.__constraints__.max_speed", "0<x<=5",
                          "conf.__constraints__.max_turn_rate", "0<x<=10",
                          "conf.__constraints__.turn_acceleration", "0<x<=100",
                          "conf.__constraints__.predict_time", "0<x<=60",
                          "conf.__constraints__.speed_samples", "1<=x<=200",
                          "conf.__constraints__.turn_samples", "1<=x<=200",
                          ""]
# </rtc-template>

PARAMETERS = ("body_radius", "speed_weight", "turn_weight", "length_weight", "interval_length", "space",
              "acceleration", "max_speed", "max_turn_rate", "turn_acceleration", "predict_time",
              "speed_samples", "turn_samples")


class ObstacleAvoidance(OpenRTM_aist.DataFlowComponentBase):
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
        self._body_radius = [0.1]
        self._speed_weight = [0.3]
        self._turn_weight = [0.3]
        self._length_weight = [0.3]
        self._interval_length = [0.3]
        self._space = [0.5]
        self._acceleration = [0.1]
        self._max_speed = [0.5]
        self._max_turn_rate = [1.0]
        self._turn_acceleration = [1.0]
        self._predict_time = [3.0]
        self._speed_samples = [20]
        self._turn_samples = [20]
        # </rtc-template>

    def onInitialize(self):
        # Bind variables and configuration variable
        for name in PARAMETERS:
            var = getattr(self, "_" + name)
            self.bindParameter(name, var, str(var[0]))

        self.addInPort("in_vel", self._in_velIn)
        self.addInPort("obstacles", self._obstaclesIn)
        self.addOutPort("out_vel", self._out_velOut)
        return RTC.RTC_OK

    def onActivated(self, ec_id):
        self._obstacles = None
        self._last = (0.0, 0.0)
        self._last_time = None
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

        now = time.time()
        rate = self.getExecutionContext(0).get_rate()
        if self._last_time is None or now - self._last_time > RESUME_AFTER:
            self._last, dt = (0.0, 0.0), 1.0 / rate  # a new avoidance starts from standstill
        else:
            dt = max(now - self._last_time, 1.0 / rate)
        self._last_time = now

        if self._obstacles is None:
            vx, va = 0.0, 0.0
        else:
            params = dict((name, getattr(self, "_" + name)[0]) for name in PARAMETERS)
            vx, va = choose_velocity(cmd.data.vx, cmd.data.va, self._obstacles, last=self._last, dt=dt,
                                     **params)
        self._last = (vx, va)
        self._d_out_vel.tm = cmd.tm
        self._d_out_vel.id = cmd.id
        self._d_out_vel.data = RTC.Velocity2D(vx, 0.0, va)
        self._d_out_vel.error = cmd.error
        self._out_velOut.write()
        return RTC.RTC_OK


def ObstacleAvoidanceInit(manager):
    profile = OpenRTM_aist.Properties(defaults_str=obstacleavoidance_spec)
    manager.registerFactory(profile, ObstacleAvoidance, OpenRTM_aist.Delete)


def MyModuleInit(manager):
    ObstacleAvoidanceInit(manager)
    comp = manager.createComponent("ObstacleAvoidance")


def main():
    mgr = OpenRTM_aist.Manager.init(sys.argv)
    mgr.setModuleInitProc(MyModuleInit)
    mgr.activateManager()
    mgr.runManager()


if __name__ == "__main__":
    main()
