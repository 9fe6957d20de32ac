<launch>
  <!-- Inspect a recorded demonstration in rviz:
         ./catkin_ws.sh launch replay bag:=demos/demo_20260101_120000_0001.bag [rate:=1.0] [start:=0] [duration:=0] [loop:=false]
       Plays the bag with clock (use_sim_time), publishes robot_description and runs
       robot_state_publisher on the recorded joint_states, regenerates the operator's screen
       (feedback_gui) from the recorded streams, draws the inspection markers and opens rviz with
       rviz/replay.rviz. An unindexed bag (killed recorder) is reindexed into a copy first; what
       the bag lacks is logged as a warning per stream (docs/inspection.md). -->
  <arg name="bag" default="" doc="the demonstration bag to play (.bag, or the .bag.active of a killed recording)"/>
  <arg name="rate" default="1.0" doc="playback speed factor"/>
  <arg name="start" default="0" doc="start this many seconds into the bag"/>
  <arg name="duration" default="0" doc="play only this many seconds from start (0: to the end); with loop, a segment over and over"/>
  <arg name="loop" default="false" doc="play the bag over and over"/>
  <arg name="rviz" default="true" doc="open rviz with rviz/replay.rviz"/>
  <arg name="gui" default="true" doc="regenerate the operator's screen (feedback_gui) on feedback/image"/>
  <arg name="reindex_dir" default="ros_home" doc="where reindexed copies of unindexed bags go (ros_home: $ROS_HOME/teleimpedance_replay)"/>

  <param name="/use_sim_time" value="true"/>
  <param name="robot_description" command="python3 -m teleimpedance.sim.urdf"/>

  <node pkg="teleimpedance" type="bag_player" name="bag_player" output="screen">
    <param name="bag" value="$(arg bag)"/>
    <param name="rate" value="$(arg rate)" type="double"/>
    <param name="start" value="$(arg start)" type="double"/>
    <param name="duration" value="$(arg duration)" type="double"/>
    <param name="loop" value="$(arg loop)"/>
    <param name="reindex_dir" value="$(eval '' if arg('reindex_dir') in ('', 'ros_home') else arg('reindex_dir'))"/>
  </node>

  <node name="robot_state_publisher" pkg="robot_state_publisher" type="robot_state_publisher"
        respawn="true">
    <param name="publish_frequency" value="50.0"/>
  </node>

  <include file="$(find teleimpedance)/launch/rviz_markers.launch"/>

  <include if="$(arg gui)" file="$(find teleimpedance)/launch/feedback_gui.launch"/>

  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" output="screen"
        args="-d $(find teleimpedance)/rviz/replay.rviz"/>
</launch>
