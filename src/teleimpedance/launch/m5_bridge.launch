<launch>
  <!-- The M5Stack Core2 interface: m5_bridge (rosserial host) and, with interface:=virtual, the
       virtual_m5 device emulator. Publishes interface/state, interface/connected, diagnostics;
       forwards interface/haptic to the device. -->
  <arg name="interface" default="virtual" doc="virtual (start virtual_m5) or device (a real Core2 connects)"/>
  <arg name="transport" default="tcp" doc="tcp (WiFi) or serial (USB); virtual needs tcp"/>
  <arg name="port" default="11411" doc="TCP port of the bridge"/>
  <arg name="bind" default="0.0.0.0" doc="listen address of the bridge (0.0.0.0: all IPv4 interfaces; 127.0.0.1: this machine only)"/>
  <arg name="allowed_addresses" default="[]" doc="YAML list of the device addresses allowed to connect, e.g. [192.168.1.42] ([]: any)"/>
  <arg name="serial_port" default="/dev/ttyUSB0" doc="serial device for transport:=serial"/>
  <arg name="baud" default="115200" doc="serial baud rate for transport:=serial"/>
  <arg name="interactive" default="false" doc="virtual_m5 reads keys from the terminal roslaunch runs in (cbreak mode: the other nodes' output stays readable, Ctrl-C stops the launch)"/>
  <arg name="config" default="$(find teleimpedance)/config/m5_bridge.yaml" doc="YAML with the m5_bridge parameters"/>
  <arg name="virtual_config" default="$(find teleimpedance)/config/virtual_m5.yaml" doc="YAML with the virtual_m5 parameters"/>
  <arg name="machine" default="local" doc="machine tag to run the bridge on (local: this host; operator, robot: see launch/machines.launch)"/>
  <!-- machine:=local (the default) runs here; a named machine is defined by the including file. -->
  <machine name="local" address="localhost" default="never"/>

  <node pkg="teleimpedance" type="m5_bridge" name="m5_bridge" output="screen" respawn="true" respawn_delay="1"
        machine="$(arg machine)">
    <rosparam command="load" file="$(arg config)" subst_value="true"/>
    <param name="transport" value="$(arg transport)"/>
    <param name="port" value="$(arg port)"/>
    <param name="bind" value="$(arg bind)"/>
    <rosparam param="allowed_addresses" subst_value="true">$(arg allowed_addresses)</rosparam>
    <param name="serial_port" value="$(arg serial_port)"/>
    <param name="baud" value="$(arg baud)"/>
  </node>

  <node if="$(eval interface == 'virtual')" pkg="teleimpedance" type="virtual_m5" name="virtual_m5"
        output="screen" respawn="true" respawn_delay="1">
    <rosparam command="load" file="$(arg virtual_config)" subst_value="true"/>
    <param name="port" value="$(arg port)"/>
    <param name="interactive" value="$(arg interactive)"/>
  </node>
</launch>
