<?xml version="1.0" encoding="UTF-8" standalone="yes"?>
<rts:RtsProfile rts:updateDate="2011-02-14T18:25:36.127+09:00" rts:creationDate="2011-02-14T17:02:11.203+09:00" rts:abstract="obstacle detection and avoidance on the mobile robot" rts:version="0.2" rts:id="RTSystem:MobileIntelligence2011:avoid:1.0" xmlns:rtsExt="http://www.openrtp.org/namespaces/rts_ext" xmlns:rts="http://www.openrtp.org/namespaces/rts" xmlns:rtcExt="http://www.openrtp.org/namespaces/rtc_ext" xmlns:rtc="http://www.openrtp.org/namespaces/rtc" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance">
    <rts:Components xsi:type="rtsExt:component_ext" rts:isRequired="true" rts:compositeType="None" rts:activeConfigurationSet="default" rts:instanceName="Simulator0" rts:pathUri="localhost/Simulator0.rtc" rts:id="RTC:MobileIntelligence2011:Simulation:Simulator:1.0.0">
        <rts:DataPorts xsi:type="rtsExt:dataport_ext" rts:name="Simulator0.vel">
            <rtsExt:Properties rtsExt:value="DataInPort" rtsExt:name="port.port_type"/>
            <rtsExt:Properties rtsExt:value="IDL:IIS/TimedVelocity2D:1.0" rtsExt:name="dataport.data_type"/>
            <rtsExt:Properties rtsExt:value="corba_cdr" rtsExt:name="dataport.interface_type"/>
            <rtsExt:Properties rtsExt:value="push,pull" rtsExt:name="dataport.dataflow_type"/>
            <rtsExt:Properties rtsExt:value="flush,new,periodic" rtsExt:name="dataport.subscription_type"/>
        </rts:DataPorts>
        <rts:DataPorts xsi:type="rtsExt:dataport_ext" rts:name="Simulator0.state">
            <rtsExt:Properties rtsExt:value="DataInPort" rtsExt:name="port.port_type"/>
            <rtsExt:Properties rtsExt:value="IDL:IIS/TimedState:1.0" rtsExt:name="dataport.data_type"/>
            <rtsExt:Properties rtsExt:value="corba_cdr" rtsExt:name="dataport.interface_type"/>
            <rtsExt:Properties rtsExt:value="push,pull" rtsExt:name="dataport.dataflow_type"/>
            <rtsExt:Properties rtsExt:value="flush,new,periodic" rtsExt:name="dataport.subscription_type"/>
        </rts:DataPorts>
        <rts:DataPorts xsi:type="rtsExt:dataport_ext" rts:name="Simulator0.pose">
            <rtsExt:Properties rtsExt:value="DataOutPort" rtsExt:name="port.port_type"/>
            <rtsExt:Properties rtsExt:value="IDL:IIS/TimedPose2D:1.0" rtsExt:name="dataport.data_type"/>
            <rtsExt:Properties rtsExt:value="corba_cdr" rtsExt:name="dataport.interface_type"/>
            <rtsExt:Properties rtsExt:value="push,pull" rtsExt:name="dataport.dataflow_type"/>
            <rtsExt:Properties rtsExt:value="flush,new,periodic" rtsExt:name="dataport.subscription_type"/>
        </rts:DataPorts>
        <rts:ConfigurationSets rts:id="default">
            <rts:ConfigurationData rts:data="../configs/worlds/default.yaml" rts:name="world"/>
            <rts:ConfigurationData rts:data="${RTCPY_RUNTIME_DIR}/urg0" rts:name="urg_device"/>
            <rts:ConfigurationData rts:data="1.0" rts:name="max_acceleration"/>
            <rts:ConfigurationData rts:data="3.0" rts:name="max_turn_acceleration"/>
        </rts:ConfigurationSets>
        <rts:ExecutionContexts xsi:type="rtsExt:execution_context_ext" rts:rate="40.0" rts:kind="PeriodicExecutionContext" rts:id="0"/>
        <rtsExt:Location rtsExt:direction="RIGHT" rtsExt:width="-1" rtsExt:height="-1" rtsExt:y="300" rtsExt:x="40"/>
    </rts:Components>
    <rts:Components xsi:type="rtsExt:component_ext" rts:isRequired="true" rts:compositeType="None" rts:activeConfigurationSet="mode0" rts:instanceName="LRFCapture_URG0" rts:pathUri="localhost/LRFCapture_URG0.rtc" rts:id="RTC:MobileIntelligence2011:Sensor:LRFCapture_URG:1.0.0">
        <rts:DataPorts xsi:type="rtsExt:dataport_ext" rts:name="LRFCapture_URG0.RangeData">
            <rtsExt:Properties rtsExt:value="DataOutPort" rtsExt:name="port.port_type"/>
            <rtsExt:Properties rtsExt:value="IDL:RTC/TimedLongSeq:1.0" rtsExt:name="dataport.data_type"/>
            <rtsExt:Properties rtsExt:value="corba_cdr" rtsExt:name="dataport.interface_type"/>
            <rtsExt:Properties rtsExt:value="push,pull" rtsExt:name="dataport.dataflow_type"/>
            <rtsExt:Properties rtsExt:value="flush,new,periodic" rtsExt:name="dataport.subscription_type"/>
        </rts:DataPorts>
        <rts:ServicePorts xsi:type="rtsExt:serviceport_ext" rts:name="LRFCapture_URG0.LRF">
            <rtsExt:Properties rtsExt:value="CorbaPort" rtsExt:name="port.port_type"/>
        </rts:ServicePorts>
        <rts:ConfigurationSets rts:id="default">
            <rts:ConfigurationData rts:data="auto" rts:name="device_port"/>
            <rts:ConfigurationData rts:data="-90" rts:name="start_deg"/>
            <rts:ConfigurationData rts:data="270" rts:name="end_deg"/>
        </rts:ConfigurationSets>
        <rts:ConfigurationSets rts:id="mode0">
            <rts:ConfigurationData rts:data="${RTCPY_RUNTIME_DIR}/urg0" rts:name="device_port"/>
            <rts:ConfigurationData rts:data="-90" rts:name="start_deg"/>
            <rts:ConfigurationData rts:data="270" rts:name="end_deg"/>
        </rts:ConfigurationSets>
        <rts:ConfigurationSets rts:id="mode1">
            <rts:ConfigurationData rts:data="auto" rts:name="device_port"/>
            <rts:ConfigurationData rts:data="0" rts:name="start_deg"/>
            <rts:ConfigurationData rts:data="180" rts:name="end_deg"/>
        </rts:ConfigurationSets>
        <rts:ConfigurationSets rts:id="mode2">
            <rts:ConfigurationData rts:data="auto" rts:name="device_port"/>
            <rts:ConfigurationData rts:data="-45" rts:name="start_deg"/>
            <rts:ConfigurationData rts:data="225" rts:name="end_deg"/>
        </rts:ConfigurationSets>
        <rts:ExecutionContexts xsi:type="rtsExt:execution_context_ext" rts:rate="40.0" rts:kind="PeriodicExecutionContext" rts:id="0"/>
        <rtsExt:Location rtsExt:direction="RIGHT" rtsExt:width="-1" rtsExt:height="-1" rtsExt:y="120" rtsExt:x="200"/>
    </rts:Components>
    <rts:Components xsi:type="rtsExt:component_ext" rts:isRequired="true" rts:compositeType="None" rts:activeConfigurationSet="default" rts:instanceName="Urg_to_Obstacles0" rts:pathUri="localhost/Urg_to_Obstacles0.rtc" rts:id="RTC:MobileIntelligence2011:Perception:Urg_to_Obstacles:1.0.0">
        <rts:DataPorts xsi:type="rtsExt:dataport_ext" rts:name="Urg_to_Obstacles0.urg">
            <rtsExt:Properties rtsExt:value="DataInPort" rtsExt:name="port.port_type"/>
            <rtsExt:Properties rtsExt:value="IDL:RTC/TimedLongSeq:1.0" rtsExt:name="dataport.data_type"/>
            <rtsExt:Properties rtsExt:value="corba_cdr" rtsExt:name="dataport.interface_type"/>
            <rtsExt:Properties rtsExt:value="push,pull" rtsExt:name="dataport.dataflow_type"/>
            <rtsExt:Properties rtsExt:value="flush,new,periodic" rtsExt:name="dataport.subscription_type"/>
        </rts:DataPorts>
        <rts:DataPorts xsi:type="rtsExt:dataport_ext" rts:name="Urg_to_Obstacles0.obstacle">
            <rtsExt:Properties rtsExt:value="DataOutPort" rtsExt:name="port.port_type"/>
            <rtsExt:Properties rtsExt:value="IDL:RTC/TimedObstacles:1.0" rtsExt:name="dataport.data_type"/>
            <rtsExt:Properties rtsExt:value="corba_cdr" rtsExt:name="dataport.interface_type"/>
            <rtsExt:Properties rtsExt:value="push,pull" rtsExt:name="dataport.dataflow_type"/>
            <rtsExt:Properties rtsExt:value="flush,new,periodic" rtsExt:name="dataport.subscription_type"/>
        </rts:DataPorts>
        <rts:ServicePorts xsi:type="rtsExt:serviceport_ext" rts:name="Urg_to_Obstacles0.LRF">
            <rtsExt:Properties rtsExt:value="CorbaPort" rtsExt:name="port.port_type"/>
        </rts:ServicePorts>
        <rts:ConfigurationSets rts:id="default">
            <rts:ConfigurationData rts:data="0.05" rts:name="obstacle_max_radius"/>
            <rts:ConfigurationData rts:data="3.0" rts:name="max_dist"/>
        </rts:ConfigurationSets>
        <rts:ExecutionContexts xsi:type="rtsExt:execution_context_ext" rts:rate="40.0" rts:kind="PeriodicExecutionContext" rts:id="0"/>
        <rtsExt:Location rtsExt:direction="RIGHT" rtsExt:width="-1" rtsExt:height="-1" rtsExt:y="120" rtsExt:x="360"/>
    </rts:Components>
    <rts:Components xsi:type="rtsExt:component_ext" rts:isRequired="true" rts:compositeType="None" rts:activeConfigurationSet="default" rts:instanceName="ObstacleMonitor0" rts:pathUri="localhost/ObstacleMonitor0.rtc" rts:id="RTC:MobileIntelligence2011:Navigation:ObstacleMonitor:1.0.0">
        <rts:DataPorts xsi:type="rtsExt:dataport_ext" rts:name="ObstacleMonitor0.in_vel">
            <rtsExt:Properties rtsExt:value="DataInPort" rtsExt:name="port.port_type"/>
            <rtsExt:Properties rtsExt:value="IDL:IIS/TimedVelocity2D:1.0" rtsExt:name="dataport.data_type"/>
            <rtsExt:Properties rtsExt:value="corba_cdr" rtsExt:name="dataport.interface_type"/>
            <rtsExt:Properties rtsExt:value="push,pull" rtsExt:name="dataport.dataflow_type"/>
            <rtsExt:Properties rtsExt:value="flush,new,periodic" rtsExt:name="dataport.subscription_type"/>
        </rts:DataPorts>
        <rts:DataPorts xsi:type="rtsExt:dataport_ext" rts:name="ObstacleMonitor0.obstacles">
            <rtsExt:Properties rtsExt:value="DataInPort" rtsExt:name="port.port_type"/>
            <rtsExt:Properties rtsExt:value="IDL:RTC/TimedObstacles:1.0" rtsExt:name="dataport.data_type"/>
            <rtsExt:Properties rtsExt:value="corba_cdr" rtsExt:name="dataport.interface_type"/>
            <rtsExt:Properties rtsExt:value="push,pull" rtsExt:name="dataport.dataflow_type"/>
            <rtsExt:Properties rtsExt:value="flush,new,periodic" rtsExt:name="dataport.subscription_type"/>
        </rts:DataPorts>
        <rts:DataPorts xsi:type="rtsExt:dataport_ext" rts:name="ObstacleMonitor0.out_vel_stp">
            <rtsExt:Properties rtsExt:value="DataOutPort" rtsExt:name="port.port_type"/>
            <rtsExt:Properties rtsExt:value="IDL:IIS/TimedVelocity2D:1.0" rtsExt:name="dataport.data_type"/>
            <rtsExt:Properties rtsExt:value="corba_cdr" rtsExt:name="dataport.interface_type"/>
            <rtsExt:Properties rtsExt:value="push,pull" rtsExt:name="dataport.dataflow_type"/>
            <rtsExt:Properties rtsExt:value="flush,new,periodic" rtsExt:name="dataport.subscription_type"/>
        </rts:DataPorts>
        <rts:DataPorts xsi:type="rtsExt:dataport_ext" rts:name="ObstacleMonitor0.obstacles_stp">
            <rtsExt:Properties rtsExt:value="DataOutPort" rtsExt:name="port.port_type"/>
            <rtsExt:Properties rtsExt:value="IDL:RTC/TimedObstacles:1.0" rtsExt:name="dataport.data_type"/>
            <rtsExt:Properties rtsExt:value="corba_cdr" rtsExt:name="dataport.interface_type"/>
            <rtsExt:Properties rtsExt:value="push,pull" rtsExt:name="dataport.dataflow_type"/>
            <rtsExt:Properties rtsExt:value="flush,new,periodic" rtsExt:name="dataport.subscription_type"/>
        </rts:DataPorts>
        <rts:DataPorts xsi:type="rtsExt:dataport_ext" rts:name="ObstacleMonitor0.out_vel_avd">
            <rtsExt:Properties rtsExt:value="DataOutPort" rtsExt:name="port.port_type"/>
            <rtsExt:Properties rtsExt:value="IDL:IIS/TimedVelocity2D:1.0" rtsExt:name="dataport.data_type"/>
            <rtsExt:Properties rtsExt:value="corba_cdr" rtsExt:name="dataport.interface_type"/>
            <rtsExt:Properties rtsExt:value="push,pull" rtsExt:name="dataport.dataflow_type"/>
            <rtsExt:Properties rtsExt:value="flush,new,periodic" rtsExt:name="dataport.subscription_type"/>
        </rts:DataPorts>
        <rts:DataPorts xsi:type="rtsExt:dataport_ext" rts:name="ObstacleMonitor0.obstacles_avd">
            <rtsExt:Properties rtsExt:value="DataOutPort" rtsExt:name="port.port_type"/>
            <rtsExt:Properties rtsExt:value="IDL:RTC/TimedObstacles:1.0" rtsExt:name="dataport.data_type"/>
            <rtsExt:Properties rtsExt:value="corba_cdr" rtsExt:name="dataport.interface_type"/>
            <rtsExt:Properties rtsExt:value="push,pull" rtsExt:name="dataport.dataflow_type"/>
            <rtsExt:Properties rtsExt:value="flush,new,periodic" rtsExt:name="dataport.subscription_type"/>
        </rts:DataPorts>
        <rts:DataPorts xsi:type="rtsExt:dataport_ext" rts:name="ObstacleMonitor0.state">
            <rtsExt:Properties rtsExt:value="DataOutPort" rtsExt:name="port.port_type"/>
            <rtsExt:Properties rtsExt:value="IDL:IIS/TimedState:1.0" rtsExt:name="dataport.data_type"/>
            <rtsExt:Properties rtsExt:value="corba_cdr" rtsExt:name="dataport.interface_type"/>
            <rtsExt:Properties rtsExt:value="push,pull" rtsExt:name="dataport.dataflow_type"/>
            <rtsExt:Properties rtsExt:value="flush,new,periodic" rtsExt:name="dataport.subscription_type"/>
        </rts:DataPorts>
        <rts:ConfigurationSets rts:id="default">
            <rts:ConfigurationData rts:data="0.3" rts:name="body_radius"/>
            <rts:ConfigurationData rts:data="0.5" rts:name="acceleration"/>
            <rts:ConfigurationData rts:data="0.3" rts:name="space"/>
            <rts:ConfigurationData rts:data="0.3" rts:name="interval_length"/>
            <rts:ConfigurationData rts:data="5.0" rts:name="waittime"/>
            <rts:ConfigurationData rts:data="0.5" rts:name="obstacle_timeout"/>
        </rts:ConfigurationSets>
        <rts:ExecutionContexts xsi:type="rtsExt:execution_context_ext" rts:rate="40.0" rts:kind="PeriodicExecutionContext" rts:id="0"/>
        <rtsExt:Location rtsExt:direction="RIGHT" rtsExt:width="-1" rtsExt:height="-1" rtsExt:y="120" rtsExt:x="520"/>
    </rts:Components>
    <rts:Components xsi:type="rtsExt:component_ext" rts:isRequired="true" rts:compositeType="None" rts:activeConfigurationSet="default" rts:instanceName="CollisionDetection0" rts:pathUri="localhost/CollisionDetection0.rtc" rts:id="RTC:MobileIntelligence2011:Navigation:CollisionDetection:1.0.0">
        <rts:DataPorts xsi:type="rtsExt:dataport_ext" rts:name="CollisionDetection0.in_vel">
            <rtsExt:Properties rtsExt:value="DataInPort" rtsExt:name="port.port_type"/>
            <rtsExt:Properties rtsExt:value="IDL:IIS/TimedVelocity2D:1.0" rtsExt:name="dataport.data_type"/>
            <rtsExt:Properties rtsExt:value="corba_cdr" rtsExt:name="dataport.interface_type"/>
            <rtsExt:Properties rtsExt:value="push,pull" rtsExt:name="dataport.dataflow_type"/>
            <rtsExt:Properties rtsExt:value="flush,new,periodic" rtsExt:name="dataport.subscription_type"/>
        </rts:DataPorts>
        <rts:DataPorts xsi:type="rtsExt:dataport_ext" rts:name="CollisionDetection0.obstacles">
            <rtsExt:Properties rtsExt:value="DataInPort" rtsExt:name="port.port_type"/>
            <rtsExt:Properties rtsExt:value="IDL:RTC/TimedObstacles:1.0" rtsExt:name="dataport.data_type"/>
            <rtsExt:Properties rtsExt:value="corba_cdr" rtsExt:name="dataport.interface_type"/>
            <rtsExt:Properties rtsExt:value="push,pull" rtsExt:name="dataport.dataflow_type"/>
            <rtsExt:Properties rtsExt:value="flush,new,periodic" rtsExt:name="dataport.subscription_type"/>
        </rts:DataPorts>
        <rts:DataPorts xsi:type="rtsExt:dataport_ext" rts:name="CollisionDetection0.out_vel">
            <rtsExt:Properties rtsExt:value="DataOutPort" rtsExt:name="port.port_type"/>
            <rtsExt:Properties rtsExt:value="IDL:IIS/TimedVelocity2D:1.0" rtsExt:name="dataport.data_type"/>
            <rtsExt:Properties rtsExt:value="corba_cdr" rtsExt:name="dataport.interface_type"/>
            <rtsExt:Properties rtsExt:value="push,pull" rtsExt:name="dataport.dataflow_type"/>
            <rtsExt:Properties rtsExt:value="flush,new,periodic" rtsExt:name="dataport.subscription_type"/>
        </rts:DataPorts>
        <rts:ConfigurationSets rts:id="default">
            <rts:ConfigurationData rts:data="0.3" rts:name="body_radius"/>
            <rts:ConfigurationData rts:data="0.5" rts:name="acceleration"/>
            <rts:ConfigurationData rts:data="0.3" rts:name="space"/>
            <rts:ConfigurationData rts:data="0.3" rts:name="interval_length"/>
        </rts:ConfigurationSets>
        <rts:ExecutionContexts xsi:type="rtsExt:execution_context_ext" rts:rate="40.0" rts:kind="PeriodicExecutionContext" rts:id="0"/>
        <rtsExt:Location rtsExt:direction="RIGHT" rtsExt:width="-1" rtsExt:height="-1" rtsExt:y="120" rtsExt:x="680"/>
    </rts:Components>
    <rts:Components xsi:type="rtsExt:component_ext" rts:isRequired="true" rts:compositeType="None" rts:activeConfigurationSet="default" rts:instanceName="ObstacleAvoidance0" rts:pathUri="localhost/ObstacleAvoidance0.rtc" rts:id="RTC:MobileIntelligence2011:Navigation:ObstacleAvoidance:1.0.0">
        <rts:DataPorts xsi:type="rtsExt:dataport_ext" rts:name="ObstacleAvoidance0.in_vel">
            <rtsExt:Properties rtsExt:value="DataInPort" rtsExt:name="port.port_type"/>
            <rtsExt:Properties rtsExt:value="IDL:IIS/TimedVelocity2D:1.0" rtsExt:name="dataport.data_type"/>
            <rtsExt:Properties rtsExt:value="corba_cdr" rtsExt:name="dataport.interface_type"/>
            <rtsExt:Properties rtsExt:value="push,pull" rtsExt:name="dataport.dataflow_type"/>
            <rtsExt:Properties rtsExt:value="flush,new,periodic" rtsExt:name="dataport.subscription_type"/>
        </rts:DataPorts>
        <rts:DataPorts xsi:type="rtsExt:dataport_ext" rts:name="ObstacleAvoidance0.obstacles">
            <rtsExt:Properties rtsExt:value="DataInPort" rtsExt:name="port.port_type"/>
            <rtsExt:Properties rtsExt:value="IDL:RTC/TimedObstacles:1.0" rtsExt:name="dataport.data_type"/>
            <rtsExt:Properties rtsExt:value="corba_cdr" rtsExt:name="dataport.interface_type"/>
            <rtsExt:Properties rtsExt:value="push,pull" rtsExt:name="dataport.dataflow_type"/>
            <rtsExt:Properties rtsExt:value="flush,new,periodic" rtsExt:name="dataport.subscription_type"/>
        </rts:DataPorts>
        <rts:DataPorts xsi:type="rtsExt:dataport_ext" rts:name="ObstacleAvoidance0.out_vel">
            <rtsExt:Properties rtsExt:value="DataOutPort" rtsExt:name="port.port_type"/>
            <rtsExt:Properties rtsExt:value="IDL:IIS/TimedVelocity2D:1.0" rtsExt:name="dataport.data_type"/>
            <rtsExt:Properties rtsExt:value="corba_cdr" rtsExt:name="dataport.interface_type"/>
            <rtsExt:Properties rtsExt:value="push,pull" rtsExt:name="dataport.dataflow_type"/>
            <rtsExt:Properties rtsExt:value="flush,new,periodic" rtsExt:name="dataport.subscription_type"/>
        </rts:DataPorts>
        <rts:ConfigurationSets rts:id="default">
            <rts:ConfigurationData rts:data="0.3" rts:name="body_radius"/>
            <rts:ConfigurationData rts:data="0.5" rts:name="acceleration"/>
            <rts:ConfigurationData rts:data="0.15" rts:name="space"/>
            <rts:ConfigurationData rts:data="0.3" rts:name="interval_length"/>
            <rts:ConfigurationData rts:data="0.3" rts:name="speed_weight"/>
            <rts:ConfigurationData rts:data="0.3" rts:name="turn_weight"/>
            <rts:ConfigurationData rts:data="0.3" rts:name="length_weight"/>
            <rts:ConfigurationData rts:data="0.4" rts:name="max_speed"/>
            <rts:ConfigurationData rts:data="1.0" rts:name="max_turn_rate"/>
            <rts:ConfigurationData rts:data="3.0" rts:name="turn_acceleration"/>
        </rts:ConfigurationSets>
        <rts:ExecutionContexts xsi:type="rtsExt:execution_context_ext" rts:rate="40.0" rts:kind="PeriodicExecutionContext" rts:id="0"/>
        <rtsExt:Location rtsExt:direction="RIGHT" rtsExt:width="-1" rtsExt:height="-1" rtsExt:y="120" rtsExt:x="840"/>
    </rts:Components>
    <rts:Components xsi:type="rtsExt:component_ext" rts:isRequired="true" rts:compositeType="None" rts:activeConfigurationSet="default" rts:instanceName="PathFollower0" rts:pathUri="localhost/PathFollower0.rtc" rts:id="RTC:MobileIntelligence2011:Navigation:PathFollower:1.0.0">
        <rts:DataPorts xsi:type="rtsExt:dataport_ext" rts:name="PathFollower0.pose">
            <rtsExt:Properties rtsExt:value="DataInPort" rtsExt:name="port.port_type"/>
            <rtsExt:Properties rtsExt:value="IDL:IIS/TimedPose2D:1.0" rtsExt:name="dataport.data_type"/>
            <rtsExt:Properties rtsExt:value="corba_cdr" rtsExt:name="dataport.interface_type"/>
            <rtsExt:Properties rtsExt:value="push,pull" rtsExt:name="dataport.dataflow_type"/>
            <rtsExt:Properties rtsExt:value="flush,new,periodic" rtsExt:name="dataport.subscription_type"/>
        </rts:DataPorts>
        <rts:DataPorts xsi:type="rtsExt:dataport_ext" rts:name="PathFollower0.vel">
            <rtsExt:Properties rtsExt:value="DataOutPort" rtsExt:name="port.port_type"/>
            <rtsExt:Properties rtsExt:value="IDL:IIS/TimedVelocity2D:1.0" rtsExt:name="dataport.data_type"/>
            <rtsExt:Properties rtsExt:value="corba_cdr" rtsExt:name="dataport.interface_type"/>
            <rtsExt:Properties rtsExt:value="push,pull" rtsExt:name="dataport.dataflow_type"/>
            <rtsExt:Properties rtsExt:value="flush,new,periodic" rtsExt:name="dataport.subscription_type"/>
        </rts:DataPorts>
        <rts:ConfigurationSets rts:id="default">
            <rts:ConfigurationData rts:data="../configs/worlds/default.yaml" rts:name="world"/>
            <rts:ConfigurationData rts:data="0.4" rts:name="cruise_speed"/>
        </rts:ConfigurationSets>
        <rts:ExecutionContexts xsi:type="rtsExt:execution_context_ext" rts:rate="40.0" rts:kind="PeriodicExecutionContext" rts:id="0"/>
        <rtsExt:Location rtsExt:direction="RIGHT" rtsExt:width="-1" rtsExt:height="-1" rtsExt:y="120" rtsExt:x="1000"/>
    </rts:Components>
    <rts:DataPortConnectors xsi:type="rtsExt:dataport_connector_ext" rts:subscriptionType="flush" rts:dataflowType="push" rts:interfaceType="corba_cdr" rts:dataType="IDL:RTC/TimedLongSeq:1.0" rts:name="RangeData_urg" rts:connectorId="3f0b7c2e-1d6a-4e55-9a41-7c1f0e2b9d10">
        <rts:sourceDataPort xsi:type="rtsExt:target_port_ext" rts:portName="LRFCapture_URG0.RangeData" rts:instanceName="LRFCapture_URG0" rts:componentId="RTC:MobileIntelligence2011:Sensor:LRFCapture_URG:1.0.0">
            <rtsExt:Properties rtsExt:value="localhost/LRFCapture_URG0.rtc" rtsExt:name="COMPONENT_PATH_ID"/>
        </rts:sourceDataPort>
        <rts:targetDataPort xsi:type="rtsExt:target_port_ext" rts:portName="Urg_to_Obstacles0.urg" rts:instanceName="Urg_to_Obstacles0" rts:componentId="RTC:MobileIntelligence2011:Perception:Urg_to_Obstacles:1.0.0">
            <rtsExt:Properties rtsExt:value="localhost/Urg_to_Obstacles0.rtc" rtsExt:name="COMPONENT_PATH_ID"/>
        </rts:targetDataPort>
        <rtsExt:Properties rtsExt:value="1" rtsExt:name="dataport.buffer.length"/>
        <rtsExt:Properties rtsExt:value="overwrite" rtsExt:name="dataport.buffer.write.full_policy"/>
        <rtsExt:Properties rtsExt:value="readback" rtsExt:name="dataport.buffer.read.empty_policy"/>
        <rtsExt:Properties rtsExt:value="little,big" rtsExt:name="dataport.serializer.cdr.endian"/>
    </rts:DataPortConnectors>
    <rts:DataPortConnectors xsi:type="rtsExt:dataport_connector_ext" rts:subscriptionType="flush" rts:dataflowType="push" rts:interfaceType="corba_cdr" rts:dataType="IDL:RTC/TimedObstacles:1.0" rts:name="obstacle_obstacles" rts:connectorId="a51c2f7d-93e0-4b8c-8f26-2d0c6b7e1a33">
        <rts:sourceDataPort xsi:type="rtsExt:target_port_ext" rts:portName="Urg_to_Obstacles0.obstacle" rts:instanceName="Urg_to_Obstacles0" rts:componentId="RTC:MobileIntelligence2011:Perception:Urg_to_Obstacles:1.0.0">
            <rtsExt:Properties rtsExt:value="localhost/Urg_to_Obstacles0.rtc" rtsExt:name="COMPONENT_PATH_ID"/>
        </rts:sourceDataPort>
        <rts:targetDataPort xsi:type="rtsExt:target_port_ext" rts:portName="ObstacleMonitor0.obstacles" rts:instanceName="ObstacleMonitor0" rts:componentId="RTC:MobileIntelligence2011:Navigation:ObstacleMonitor:1.0.0">
            <rtsExt:Properties rtsExt:value="localhost/ObstacleMonitor0.rtc" rtsExt:name="COMPONENT_PATH_ID"/>
        </rts:targetDataPort>
        <rtsExt:Properties rtsExt:value="1" rtsExt:name="dataport.buffer.length"/>
        <rtsExt:Properties rtsExt:value="overwrite" rtsExt:name="dataport.buffer.write.full_policy"/>
        <rtsExt:Properties rtsExt:value="readback" rtsExt:name="dataport.buffer.read.empty_policy"/>
        <rtsExt:Properties rtsExt:value="little,big" rtsExt:name="dataport.serializer.cdr.endian"/>
    </rts:DataPortConnectors>
    <rts:DataPortConnectors xsi:type="rtsExt:dataport_connector_ext" rts:subscriptionType="flush" rts:dataflowType="push" rts:interfaceType="corba_cdr" rts:dataType="IDL:IIS/TimedPose2D:1.0" rts:name="pose_pose" rts:connectorId="0c9e4d18-6b2a-4f07-b3d5-91e8a6c47f52">
        <rts:sourceDataPort xsi:type="rtsExt:target_port_ext" rts:portName="Simulator0.pose" rts:instanceName="Simulator0" rts:componentId="RTC:MobileIntelligence2011:Simulation:Simulator:1.0.0">
            <rtsExt:Properties rtsExt:value="localhost/Simulator0.rtc" rtsExt:name="COMPONENT_PATH_ID"/>
        </rts:sourceDataPort>
        <rts:targetDataPort xsi:type="rtsExt:target_port_ext" rts:portName="PathFollower0.pose" rts:instanceName="PathFollower0" rts:componentId="RTC:MobileIntelligence2011:Navigation:PathFollower:1.0.0">
            <rtsExt:Properties rtsExt:value="localhost/PathFollower0.rtc" rtsExt:name="COMPONENT_PATH_ID"/>
        </rts:targetDataPort>
        <rtsExt:Properties rtsExt:value="1" rtsExt:name="dataport.buffer.length"/>
        <rtsExt:Properties rtsExt:value="overwrite" rtsExt:name="dataport.buffer.write.full_policy"/>
        <rtsExt:Properties rtsExt:value="readback" rtsExt:name="dataport.buffer.read.empty_policy"/>
        <rtsExt:Properties rtsExt:value="little,big" rtsExt:name="dataport.serializer.cdr.endian"/>
    </rts:DataPortConnectors>
    <rts:DataPortConnectors xsi:type="rtsExt:dataport_connector_ext" rts:subscriptionType="flush" rts:dataflowType="push" rts:interfaceType="corba_cdr" rts:dataType="IDL:IIS/TimedVelocity2D:1.0" rts:name="vel_in_vel" rts:connectorId="d27a6f40-5c13-4e9b-a8f1-6b3c0d92e764">
        <rts:sourceDataPort xsi:type="rtsExt:target_port_ext" rts:portName="PathFollower0.vel" rts:instanceName="PathFollower0" rts:componentId="RTC:MobileIntelligence2011:Navigation:PathFollower:1.0.0">
            <rtsExt:Properties rtsExt:value="localhost/PathFollower0.rtc" rtsExt:name="COMPONENT_PATH_ID"/>
        </rts:sourceDataPort>
        <rts:targetDataPort xsi:type="rtsExt:target_port_ext" rts:portName="ObstacleMonitor0.in_vel" rts:instanceName="ObstacleMonitor0" rts:componentId="RTC:MobileIntelligence2011:Navigation:ObstacleMonitor:1.0.0">
            <rtsExt:Properties rtsExt:value="localhost/ObstacleMonitor0.rtc" rtsExt:name="COMPONENT_PATH_ID"/>
        </rts:targetDataPort>
        <rtsExt:Properties rtsExt:value="1" rtsExt:name="dataport.buffer.length"/>
        <rtsExt:Properties rtsExt:value="overwrite" rtsExt:name="dataport.buffer.write.full_policy"/>
        <rtsExt:Properties rtsExt:value="readback" rtsExt:name="dataport.buffer.read.empty_policy"/>
        <rtsExt:Properties rtsExt:value="little,big" rtsExt:name="dataport.serializer.cdr.endian"/>
    </rts:DataPortConnectors>
    <rts:DataPortConnectors xsi:type="rtsExt:dataport_connector_ext" rts:subscriptionType="flush" rts:dataflowType="push" rts:interfaceType="corba_cdr" rts:dataType="IDL:IIS/TimedVelocity2D:1.0" rts:name="out_vel_stp_in_vel" rts:connectorId="8e1f3a5b-0d74-4c2e-9b68-f5a2c71d0e85">
        <rts:sourceDataPort xsi:type="rtsExt:target_port_ext" rts:portName="ObstacleMonitor0.out_vel_stp" rts:instanceName="ObstacleMonitor0" rts:componentId="RTC:MobileIntelligence2011:Navigation:ObstacleMonitor:1.0.0">
            <rtsExt:Properties rtsExt:value="localhost/ObstacleMonitor0.rtc" rtsExt:name="COMPONENT_PATH_ID"/>
        </rts:sourceDataPort>
        <rts:targetDataPort xsi:type="rtsExt:target_port_ext" rts:portName="CollisionDetection0.in_vel" rts:instanceName="CollisionDetection0" rts:componentId="RTC:MobileIntelligence2011:Navigation:CollisionDetection:1.0.0">
            <rtsExt:Properties rtsExt:value="localhost/CollisionDetection0.rtc" rtsExt:name="COMPONENT_PATH_ID"/>
        </rts:targetDataPort>
        <rtsExt:Properties rtsExt:value="1" rtsExt:name="dataport.buffer.length"/>
        <rtsExt:Properties rtsExt:value="overwrite" rtsExt:name="dataport.buffer.write.full_policy"/>
        <rtsExt:Properties rtsExt:value="readback" rtsExt:name="dataport.buffer.read.empty_policy"/>
        <rtsExt:Properties rtsExt:value="little,big" rtsExt:name="dataport.serializer.cdr.endian"/>
    </rts:DataPortConnectors>
    <rts:DataPortConnectors xsi:type="rtsExt:dataport_connector_ext" rts:subscriptionType="flush" rts:dataflowType="push" rts:interfaceType="corba_cdr" rts:dataType="IDL:RTC/TimedObstacles:1.0" rts:name="obstacles_stp_obstacles" rts:connectorId="61b0c9d2-7e35-4a18-8c4f-3d9e2b5a7f96">
        <rts:sourceDataPort xsi:type="rtsExt:target_port_ext" rts:portName="ObstacleMonitor0.obstacles_stp" rts:instanceName="ObstacleMonitor0" rts:componentId="RTC:MobileIntelligence2011:Navigation:ObstacleMonitor:1.0.0">
            <rtsExt:Properties rtsExt:value="localhost/ObstacleMonitor0.rtc" rtsExt:name="COMPONENT_PATH_ID"/>
        </rts:sourceDataPort>
        <rts:targetDataPort xsi:type="rtsExt:target_port_ext" rts:portName="CollisionDetection0.obstacles" rts:instanceName="CollisionDetection0" rts:componentId="RTC:MobileIntelligence2011:Navigation:CollisionDetection:1.0.0">
            <rtsExt:Properties rtsExt:value="localhost/CollisionDetection0.rtc" rtsExt:name="COMPONENT_PATH_ID"/>
        </rts:targetDataPort>
        <rtsExt:Properties rtsExt:value="1" rtsExt:name="dataport.buffer.length"/>
        <rtsExt:Properties rtsExt:value="overwrite" rtsExt:name="dataport.buffer.write.full_policy"/>
        <rtsExt:Properties rtsExt:value="readback" rtsExt:name="dataport.buffer.read.empty_policy"/>
        <rtsExt:Properties rtsExt:value="little,big" rtsExt:name="dataport.serializer.cdr.endian"/>
    </rts:DataPortConnectors>
    <rts:DataPortConnectors xsi:type="rtsExt:dataport_connector_ext" rts:subscriptionType="flush" rts:dataflowType="push" rts:interfaceType="corba_cdr" rts:dataType="IDL:IIS/TimedVelocity2D:1.0" rts:name="out_vel_avd_in_vel" rts:connectorId="f4a83e17-29cb-4d60-a5e2-8c1b7f06d3a7">
        <rts:sourceDataPort xsi:type="rtsExt:target_port_ext" rts:portName="ObstacleMonitor0.out_vel_avd" rts:instanceName="ObstacleMonitor0" rts:componentId="RTC:MobileIntelligence2011:Navigation:ObstacleMonitor:1.0.0">
            <rtsExt:Properties rtsExt:value="localhost/ObstacleMonitor0.rtc" rtsExt:name="COMPONENT_PATH_ID"/>
        </rts:sourceDataPort>
        <rts:targetDataPort xsi:type="rtsExt:target_port_ext" rts:portName="ObstacleAvoidance0.in_vel" rts:instanceName="ObstacleAvoidance0" rts:componentId="RTC:MobileIntelligence2011:Navigation:ObstacleAvoidance:1.0.0">
            <rtsExt:Properties rtsExt:value="localhost/ObstacleAvoidance0.rtc" rtsExt:name="COMPONENT_PATH_ID"/>
        </rts:targetDataPort>
        <rtsExt:Properties rtsExt:value="1" rtsExt:name="dataport.buffer.length"/>
        <rtsExt:Properties rtsExt:value="overwrite" rtsExt:name="dataport.buffer.write.full_policy"/>
        <rtsExt:Properties rtsExt:value="readback" rtsExt:name="dataport.buffer.read.empty_policy"/>
        <rtsExt:Properties rtsExt:value="little,big" rtsExt:name="dataport.serializer.cdr.endian"/>
    </rts:DataPortConnectors>
    <rts:DataPortConnectors xsi:type="rtsExt:dataport_connector_ext" rts:subscriptionType="flush" rts:dataflowType="push" rts:interfaceType="corba_cdr" rts:dataType="IDL:RTC/TimedObstacles:1.0" rts:name="obstacles_avd_obstacles" rts:connectorId="2b7d5e91-c068-4f3a-b1d4-e97a05c6f8b8">
        <rts:sourceDataPort xsi:type="rtsExt:target_port_ext" rts:portName="ObstacleMonitor0.obstacles_avd" rts:instanceName="ObstacleMonitor0" rts:componentId="RTC:MobileIntelligence2011:Navigation:ObstacleMonitor:1.0.0">
            <rtsExt:Properties rtsExt:value="localhost/ObstacleMonitor0.rtc" rtsExt:name="COMPONENT_PATH_ID"/>
        </rts:sourceDataPort>
        <rts:targetDataPort xsi:type="rtsExt:target_port_ext" rts:portName="ObstacleAvoidance0.obstacles" rts:instanceName="ObstacleAvoidance0" rts:componentId="RTC:MobileIntelligence2011:Navigation:ObstacleAvoidance:1.0.0">
            <rtsExt:Properties rtsExt:value="localhost/ObstacleAvoidance0.rtc" rtsExt:name="COMPONENT_PATH_ID"/>
        </rts:targetDataPort>
        <rtsExt:Properties rtsExt:value="1" rtsExt:name="dataport.buffer.length"/>
        <rtsExt:Properties rtsExt:value="overwrite" rtsExt:name="dataport.buffer.write.full_policy"/>
        <rtsExt:Properties rtsExt:value="readback" rtsExt:name="dataport.buffer.read.empty_policy"/>
        <rtsExt:Properties rtsExt:value="little,big" rtsExt:name="dataport.serializer.cdr.endian"/>
    </rts:DataPortConnectors>
    <rts:DataPortConnectors xsi:type="rtsExt:dataport_connector_ext" rts:subscriptionType="flush" rts:dataflowType="push" rts:interfaceType="corba_cdr" rts:dataType="IDL:IIS/TimedVelocity2D:1.0" rts:name="out_vel_vel" rts:connectorId="95c2e0a4-3f71-4b8d-96e5-0a4d8c2b1fc9">
        <rts:sourceDataPort xsi:type="rtsExt:target_port_ext" rts:portName="CollisionDetection0.out_vel" rts:instanceName="CollisionDetection0" rts:componentId="RTC:MobileIntelligence2011:Navigation:CollisionDetection:1.0.0">
            <rtsExt:Properties rtsExt:value="localhost/CollisionDetection0.rtc" rtsExt:name="COMPONENT_PATH_ID"/>
        </rts:sourceDataPort>
        <rts:targetDataPort xsi:type="rtsExt:target_port_ext" rts:portName="Simulator0.vel" rts:instanceName="Simulator0" rts:componentId="RTC:MobileIntelligence2011:Simulation:Simulator:1.0.0">
            <rtsExt:Properties rtsExt:value="localhost/Simulator0.rtc" rtsExt:name="COMPONENT_PATH_ID"/>
        </rts:targetDataPort>
        <rtsExt:Properties rtsExt:value="1" rtsExt:name="dataport.buffer.length"/>
        <rtsExt:Properties rtsExt:value="overwrite" rtsExt:name="dataport.buffer.write.full_policy"/>
        <rtsExt:Properties rtsExt:value="readback" rtsExt:name="dataport.buffer.read.empty_policy"/>
        <rtsExt:Properties rtsExt:value="little,big" rtsExt:name="dataport.serializer.cdr.endian"/>
    </rts:DataPortConnectors>
    <rts:DataPortConnectors xsi:type="rtsExt:dataport_connector_ext" rts:subscriptionType="flush" rts:dataflowType="push" rts:interfaceType="corba_cdr" rts:dataType="IDL:IIS/TimedVelocity2D:1.0" rts:name="out_vel_vel" rts:connectorId="c8f61b3d-e402-4a97-8d5c-b2e9f07a14da">
        <rts:sourceDataPort xsi:type="rtsExt:target_port_ext" rts:portName="ObstacleAvoidance0.out_vel" rts:instanceName="ObstacleAvoidance0" rts:componentId="RTC:MobileIntelligence2011:Navigation:ObstacleAvoidance:1.0.0">
            <rtsExt:Properties rtsExt:value="localhost/ObstacleAvoidance0.rtc" rtsExt:name="COMPONENT_PATH_ID"/>
        </rts:sourceDataPort>
        <rts:targetDataPort xsi:type="rtsExt:target_port_ext" rts:portName="Simulator0.vel" rts:instanceName="Simulator0" rts:componentId="RTC:MobileIntelligence2011:Simulation:Simulator:1.0.0">
            <rtsExt:Properties rtsExt:value="localhost/Simulator0.rtc" rtsExt:name="COMPONENT_PATH_ID"/>
        </rts:targetDataPort>
        <rtsExt:Properties rtsExt:value="1" rtsExt:name="dataport.buffer.length"/>
        <rtsExt:Properties rtsExt:value="overwrite" rtsExt:name="dataport.buffer.write.full_policy"/>
        <rtsExt:Properties rtsExt:value="readback" rtsExt:name="dataport.buffer.read.empty_policy"/>
        <rtsExt:Properties rtsExt:value="little,big" rtsExt:name="dataport.serializer.cdr.endian"/>
    </rts:DataPortConnectors>
    <rts:DataPortConnectors xsi:type="rtsExt:dataport_connector_ext" rts:subscriptionType="flush" rts:dataflowType="push" rts:interfaceType="corba_cdr" rts:dataType="IDL:IIS/TimedState:1.0" rts:name="state_state" rts:connectorId="4e0d9a72-b15f-4c36-a7e8-1f5c3d8b62eb">
        <rts:sourceDataPort xsi:type="rtsExt:target_port_ext" rts:portName="ObstacleMonitor0.state" rts:instanceName="ObstacleMonitor0" rts:componentId="RTC:MobileIntelligence2011:Navigation:ObstacleMonitor:1.0.0">
            <rtsExt:Properties rtsExt:value="localhost/ObstacleMonitor0.rtc" rtsExt:name="COMPONENT_PATH_ID"/>
        </rts:sourceDataPort>
        <rts:targetDataPort xsi:type="rtsExt:target_port_ext" rts:portName="Simulator0.state" rts:instanceName="Simulator0" rts:componentId="RTC:MobileIntelligence2011:Simulation:Simulator:1.0.0">
            <rtsExt:Properties rtsExt:value="localhost/Simulator0.rtc" rtsExt:name="COMPONENT_PATH_ID"/>
        </rts:targetDataPort>
        <rtsExt:Properties rtsExt:value="overwrite" rtsExt:name="dataport.buffer.write.full_policy"/>
        <rtsExt:Properties rtsExt:value="readback" rtsExt:name="dataport.buffer.read.empty_policy"/>
        <rtsExt:Properties rtsExt:value="little,big" rtsExt:name="dataport.serializer.cdr.endian"/>
    </rts:DataPortConnectors>
    <rts:ServicePortConnectors xsi:type="rtsExt:serviceport_connector_ext" rts:name="LRF_LRF" rts:connectorId="7a3c1e5f-8b90-4d24-b6a1-c4e7d25f903c">
        <rts:sourceServicePort xsi:type="rtsExt:target_port_ext" rts:portName="Urg_to_Obstacles0.LRF" rts:instanceName="Urg_to_Obstacles0" rts:componentId="RTC:MobileIntelligence2011:Perception:Urg_to_Obstacles:1.0.0">
            <rtsExt:Properties rtsExt:value="localhost/Urg_to_Obstacles0.rtc" rtsExt:name="COMPONENT_PATH_ID"/>
        </rts:sourceServicePort>
        <rts:targetServicePort xsi:type="rtsExt:target_port_ext" rts:portName="LRFCapture_URG0.LRF" rts:instanceName="LRFCapture_URG0" rts:componentId="RTC:MobileIntelligence2011:Sensor:LRFCapture_URG:1.0.0">
            <rtsExt:Properties rtsExt:value="localhost/LRFCapture_URG0.rtc" rtsExt:name="COMPONENT_PATH_ID"/>
        </rts:targetServicePort>
    </rts:ServicePortConnectors>
    <rts:StartUp>
        <rts:targets xsi:type="rtsExt:condition_ext" rts:sequence="0">
            <rts:TargetComponent xsi:type="rtsExt:target_executioncontext_ext" rts:id="0" rts:instanceName="Simulator0" rts:componentId="RTC:MobileIntelligence2011:Simulation:Simulator:1.0.0"/>
        </rts:targets>
        <rts:targets xsi:type="rtsExt:condition_ext" rts:sequence="1">
            <rts:TargetComponent xsi:type="rtsExt:target_executioncontext_ext" rts:id="0" rts:instanceName="LRFCapture_URG0" rts:componentId="RTC:MobileIntelligence2011:Sensor:LRFCapture_URG:1.0.0"/>
        </rts:targets>
        <rts:targets xsi:type="rtsExt:condition_ext" rts:sequence="2">
            <rts:TargetComponent xsi:type="rtsExt:target_executioncontext_ext" rts:id="0" rts:instanceName="Urg_to_Obstacles0" rts:componentId="RTC:MobileIntelligence2011:Perception:Urg_to_Obstacles:1.0.0"/>
        </rts:targets>
        <rts:targets xsi:type="rtsExt:condition_ext" rts:sequence="3">
            <rts:TargetComponent xsi:type="rtsExt:target_executioncontext_ext" rts:id="0" rts:instanceName="ObstacleMonitor0" rts:componentId="RTC:MobileIntelligence2011:Navigation:ObstacleMonitor:1.0.0"/>
        </rts:targets>
        <rts:targets xsi:type="rtsExt:condition_ext" rts:sequence="4">
            <rts:TargetComponent xsi:type="rtsExt:target_executioncontext_ext" rts:id="0" rts:instanceName="CollisionDetection0" rts:componentId="RTC:MobileIntelligence2011:Navigation:CollisionDetection:1.0.0"/>
        </rts:targets>
        <rts:targets xsi:type="rtsExt:condition_ext" rts:sequence="5">
            <rts:TargetComponent xsi:type="rtsExt:target_executioncontext_ext" rts:id="0" rts:instanceName="ObstacleAvoidance0" rts:componentId="RTC:MobileIntelligence2011:Navigation:ObstacleAvoidance:1.0.0"/>
        </rts:targets>
        <rts:targets xsi:type="rtsExt:condition_ext" rts:sequence="6">
            <rts:TargetComponent xsi:type="rtsExt:target_executioncontext_ext" rts:id="0" rts:instanceName="PathFollower0" rts:componentId="RTC:MobileIntelligence2011:Navigation:PathFollower:1.0.0"/>
        </rts:targets>
    </rts:StartUp>
    <rts:ShutDown>
        <rts:targets xsi:type="rtsExt:condition_ext" rts:sequence="0">
            <rts:TargetComponent xsi:type="rtsExt:target_executioncontext_ext" rts:id="0" rts:instanceName="PathFollower0" rts:componentId="RTC:MobileIntelligence2011:Navigation:PathFollower:1.0.0"/>
        </rts:targets>
        <rts:targets xsi:type="rtsExt:condition_ext" rts:sequence="1">
            <rts:TargetComponent xsi:type="rtsExt:target_executioncontext_ext" rts:id="0" rts:instanceName="ObstacleAvoidance0" rts:componentId="RTC:MobileIntelligence2011:Navigation:ObstacleAvoidance:1.0.0"/>
        </rts:targets>
        <rts:targets xsi:type="rtsExt:condition_ext" rts:sequence="2">
            <rts:TargetComponent xsi:type="rtsExt:target_executioncontext_ext" rts:id="0" rts:instanceName="CollisionDetection0" rts:componentId="RTC:MobileIntelligence2011:Navigation:CollisionDetection:1.0.0"/>
        </rts:targets>
        <rts:targets xsi:type="rtsExt:condition_ext" rts:sequence="3">
            <rts:TargetComponent xsi:type="rtsExt:target_executioncontext_ext" rts:id="0" rts:instanceName="ObstacleMonitor0" rts:componentId="RTC:MobileIntelligence2011:Navigation:ObstacleMonitor:1.0.0"/>
        </rts:targets>
        <rts:targets xsi:type="rtsExt:condition_ext" rts:sequence="4">
            <rts:TargetComponent xsi:type="rtsExt:target_executioncontext_ext" rts:id="0" rts:instanceName="Urg_to_Obstacles0" rts:componentId="RTC:MobileIntelligence2011:Perception:Urg_to_Obstacles:1.0.0"/>
        </rts:targets>
        <rts:targets xsi:type="rtsExt:condition_ext" rts:sequence="5">
            <rts:TargetComponent xsi:type="rtsExt:target_executioncontext_ext" rts:id="0" rts:instanceName="LRFCapture_URG0" rts:componentId="RTC:MobileIntelligence2011:Sensor:LRFCapture_URG:1.0.0"/>
        </rts:targets>
        <rts:targets xsi:type="rtsExt:condition_ext" rts:sequence="6">
            <rts:TargetComponent xsi:type="rtsExt:target_executioncontext_ext" rts:id="0" rts:instanceName="Simulator0" rts:componentId="RTC:MobileIntelligence2011:Simulation:Simulator:1.0.0"/>
        </rts:targets>
    </rts:ShutDown>
</rts:RtsProfile>
