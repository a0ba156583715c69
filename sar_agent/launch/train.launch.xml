<!-- sar node graph for a full ROS 2 install (colcon build; ros2 launch sar_agent train.launch.xml).
     The same graph without `launch`: launch_scripts/sar_launch.py. -->
<launch>
  <arg name="mode" default="train" description="train | eval | random"/>
  <arg name="preset" default="paper" description="paper | strong | strong_dr (strong trained with domain randomization)"/>
  <arg name="episodes" default="400"/>
  <arg name="eval_episodes" default="40"/>
  <arg name="output_dir" default="runs/default"/>
  <arg name="seed" default="0"/>
  <!-- DDS stays on this host; widen it for a real robot (see README). -->
  <set_env name="ROS_AUTOMATIC_DISCOVERY_RANGE" value="LOCALHOST"/>

  <!-- A simulator that dies is started again (at most 5 times); the agent notices it lost the
       world, waits for it and runs the broken episode again from its start. -->
  <node pkg="sar_sim" exec="sim_node" name="sar_sim" output="screen"
        respawn="true" respawn_delay="2.0" respawn_max_retries="5">
    <param from="$(find-pkg-share sar_sim)/config/sim.yaml"/>
  </node>

  <!-- launch restarts a node whatever its exit code, a finished agent too, so the agent ends the
       launch instead: started again, it resumes from its checkpoint. (sar_launch.py restarts an
       agent that failed, and only then.) -->
  <node pkg="sar_agent" exec="agent_node" name="sar_agent" output="screen" on_exit="shutdown">
    <param from="$(find-pkg-share sar_agent)/config/agent.yaml"/>
    <param name="mode" value="$(var mode)"/>
    <param name="preset" value="$(var preset)"/>
    <param name="episodes" value="$(var episodes)"/>
    <param name="eval_episodes" value="$(var eval_episodes)"/>
    <param name="output_dir" value="$(var output_dir)"/>
    <param name="seed" value="$(var seed)"/>
    <param name="use_sim_time" value="true"/>
  </node>
</launch>
