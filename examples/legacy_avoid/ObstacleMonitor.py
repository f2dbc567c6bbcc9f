#!/usr/bin/env python
# -*- coding: utf-8 -*-
# -*- Python -*-

"""
 @file ObstacleMonitor.py
 @brief obstacle monitor: watches the commanded path and chooses who drives (stop side / avoid side)
 @date  2011/02/14

 The state machine is the project's rtcpy_components.obstacle_monitor.MonitorStateMachine, used as a library;
 this file is the OpenRTM shell (ports, configuration, callbacks, data conversion).
"""
import math
import sys
import time
sys.path.append(".")

# Import RTM module
import RTC
import IIS
import OpenRTM_aist

import numpy

from rtcpy_components.obstacle_monitor import STATE_PERIOD, STOPPED, MonitorStateMachine

# This module's spesification
# <rtc-template block="module_spec">
obstaclemonitor_spec = ["implementation_id", "ObstacleMonitor",
                        "type_name",         "ObstacleMonitor",
                        "description",       "obstacle monitor",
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
                        "conf.default.point_thread_1", "400.0",
                        "conf.default.point_thread_2", "550.0",
                        "conf.default.waittime", "5.0",
                        "conf.default.obstacle_timeout", "0.5",
                        "conf.default.keep_clear", "0.0",
                        "conf.__constraints__.body_radius", "0<x<=5",
                        "conf.__constraints__.interval_length", "0<=x<=10",
                        "conf.__constraints__.space", "0<=x<=10",
                        "conf.__constraints__.acceleration", "0<x<=10",
                        "conf.__constraints__.waittime", "0<=x<=3600",
                        "conf.__constraints__.obstacle_timeout", "0<x<=60",
                        "conf.__constraints__.keep_clear", "0<=x<=5",
                        ""]
# </rtc-template>



def velocity(tm, vx, va, like):
    return IIS.TimedVelocity2D(tm, like.id, RTC.Velocity2D(vx, 0.0, va), like.error)


def time_of(seconds):
    sec = int(math.floor(seconds))
    return RTC.Time(sec, min(int(round((seconds - sec) * 1e9)), 999999999))


class ObstacleMonitor(OpenRTM_aist.DataFlowComponentBase):
    def __init__(self, manager):
        OpenRTM_aist.DataFlowComponentBase.__init__(self, manager)

        self._d_in_vel = IIS.TimedVelocity2D(RTC.Time(0, 0), [], RTC.Velocity2D(0.0, 0.0, 0.0), [])
        self._in_velIn = OpenRTM_aist.InPort("in_vel", self._d_in_vel)
        self._d_obstacles = RTC.TimedObstacles(RTC.Time(0, 0), [])
        self._obstaclesIn = OpenRTM_aist.InPort("obstacles", self._d_obstacles)

        self._d_out_vel_stp = IIS.TimedVelocity2D(RTC.Time(0, 0), [], RTC.Velocity2D(0.0, 0.0, 0.0), [])
        self._out_vel_stpOut = OpenRTM_aist.OutPort("out_vel_stp", self._d_out_vel_stp)
        self._d_obstacles_stp = RTC.TimedObstacles(RTC.Time(0, 0), [])
        self._obstacles_stpOut = OpenRTM_aist.OutPort("obstacles_stp", self._d_obstacles_stp)
        self._d_out_vel_avd = IIS.TimedVelocity2D(RTC.Time(0, 0), [], RTC.Velocity2D(0.0, 0.0, 0.0), [])
        self._out_vel_avdOut = OpenRTM_aist.OutPort("out_vel_avd", self._d_out_vel_avd)
        self._d_obstacles_avd = RTC.TimedObstacles(RTC.Time(0, 0), [])
        self._obstacles_avdOut = OpenRTM_aist.OutPort("obstacles_avd", self._d_obstacles_avd)
        self._d_state = IIS.TimedState(RTC.Time(0, 0), 0, False)
        self._stateOut = OpenRTM_aist.OutPort("state", self._d_state)

        # initialize of configuration-data.
        # <rtc-template block="init_conf_param">
        self._body_radius = [0.1]
        self._speed_weight = [0.3]
        self._turn_weight = [0.3]
        self._length_weight = [0.3]
        self._interval_length = [0.3]
        self._space = [0.5]
        self._acceleration = [0.1]
        self._point_thread_1 = [400.0]
        self._point_thread_2 = [550.0]
        self._waittime = [5.0]
        self._obstacle_timeout = [0.5]
        self._keep_clear = [0.0]
        # </rtc-template>

    def onInitialize(self):
        # Bind variables and configuration variable
        self.bindParameter("body_radius", self._body_radius, "0.1")
        self.bindParameter("speed_weight", self._speed_weight, "0.3")
        self.bindParameter("turn_weight", self._turn_weight, "0.3")
        self.bindParameter("length_weight", self._length_weight, "0.3")
        self.bindParameter("interval_length", self._interval_length, "0.3")
        self.bindParameter("space", self._space, "0.5")
        self.bindParameter("acceleration", self._acceleration, "0.1")
        self.bindParameter("point_thread_1", self._point_thread_1, "400.0")
        self.bindParameter("point_thread_2", self._point_thread_2, "550.0")
        self.bindParameter("waittime", self._waittime, "5.0")
        self.bindParameter("obstacle_timeout", self._obstacle_timeout, "0.5")
        self.bindParameter("keep_clear", self._keep_clear, "0.0")

        self.addInPort("in_vel", self._in_velIn)
        self.addInPort("obstacles", self._obstaclesIn)
        self.addOutPort("out_vel_stp", self._out_vel_stpOut)
        self.addOutPort("obstacles_stp", self._obstacles_stpOut)
        self.addOutPort("out_vel_avd", self._out_vel_avdOut)
        self.addOutPort("obstacles_avd", self._obstacles_avdOut)
        self.addOutPort("state", self._stateOut)
        return RTC.RTC_OK

    def _settings(self):
        return (self._body_radius[0], self._acceleration[0], self._space[0], self._interval_length[0],
                self._waittime[0], self._obstacle_timeout[0], self._keep_clear[0])

    def _new_machine(self):
        self._machine_settings = self._settings()
        b, a, s, i, w, t, k = self._machine_settings
        return MonitorStateMachine(body_radius=b, acceleration=a, space=s, interval_length=i, waittime=w,
                                   obstacle_timeout=t, keep_clear=k)

    def onActivated(self, ec_id):
        self._machine = self._new_machine()
        self._obstacles = None
        self._obstacles_xyr = None
        self._obstacles_arrival = None
        self._state_written = -float("inf")
        return RTC.RTC_OK

    def onExecute(self, ec_id):
        if self._settings() != self._machine_settings:  # the configuration changed: keep the state
            state, stopped_at = self._machine.state, self._machine.stopped_at
            self._machine = self._new_machine()
            self._machine.state, self._machine.stopped_at = state, stopped_at

        now = time.time()
        fresh = None
        while self._obstaclesIn.isNew():
            fresh = self._obstaclesIn.read()
        if fresh is not None:
            self._obstacles = fresh
            self._obstacles_arrival = now
            if fresh.obstacles:
                self._obstacles_xyr = numpy.array([[o.x, o.y, o.r] for o in fresh.obstacles])
            else:
                self._obstacles_xyr = numpy.zeros((0, 3))

        cmd = None
        while self._in_velIn.isNew():
            cmd = self._in_velIn.read()
        if cmd is None:
            self._write_state(now, False, None)
            return RTC.RTC_OK

        obs = self._obstacles
        decision = self._machine.step(now, (cmd.data.vx, cmd.data.va),
                                      self._obstacles_xyr if obs is not None else None,
                                      obs.tm.sec + obs.tm.nsec * 1e-9 if obs is not None else None,
                                      self._obstacles_arrival)
        if decision.zero_velocity:
            vel = velocity(cmd.tm, 0.0, 0.0, cmd)
        else:
            vel = cmd
        if decision.side == "stp":
            self._out_vel_stpOut.write(vel)
            if fresh is not None:
                self._obstacles_stpOut.write(fresh)
        else:
            self._out_vel_avdOut.write(vel)
            if fresh is not None:
                self._obstacles_avdOut.write(fresh)
        if decision.changed:
            print("ObstacleMonitor: state %s (s_free %.2f m)" % (decision.state.name, self._machine.s_free))
        self._write_state(now, decision.changed, cmd.tm)
        return RTC.RTC_OK

    def _write_state(self, now, force, tm):
        if force or now - self._state_written >= STATE_PERIOD:
            st = self._machine.state
            self._d_state.tm = tm if tm is not None else time_of(now)
            self._d_state.id = int(st)
            self._d_state.isStop = st in STOPPED
            self._stateOut.write()
            self._state_written = now


def ObstacleMonitorInit(manager):
    profile = OpenRTM_aist.Properties(defaults_str=obstaclemonitor_spec)
    manager.registerFactory(profile, ObstacleMonitor, OpenRTM_aist.Delete)


def MyModuleInit(manager):
    ObstacleMonitorInit(manager)
    comp = manager.createComponent("ObstacleMonitor")


def main():
    mgr = OpenRTM_aist.Manager.init(sys.argv)
    mgr.setModuleInitProc(MyModuleInit)
    mgr.activateManager()
    mgr.runManager()


if __name__ == "__main__":
    main()
