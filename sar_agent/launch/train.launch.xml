<!-- sar node graph for a full ROS 2 install (colcon build; ros2 launch sar_agent train.launch.xml).
     The same graph without `launch`: launch_scripts/sar_launch.py. -->
<launch>
  <arg name="mode" default="train" description="train | eval | random"/>
  <arg name="preset" default="paper" description="paper | strong | strong_nature (strong with the NatureCNN encoder) | strong_dr (strong trained with domain randomization)"/>
  <arg name="episodes" default="400"/>
  <arg name="eval_episodes" default="40"/>
  <arg name="output_dir" default="runs/default"/>
  <arg name="seed" default="0"/>
  <arg name="robots" default="1"
       description="simulators one agent steps together (1-4); more than 1: namespaces /robot0 ..., no /clock"/>
  <!-- DDS stays on this host; widen it for a real robot (see README). -->
  <set_env name="ROS_AUTOMATIC_DISCOVERY_RANGE" value="LOCALHOST"/>

  <!-- A simulator that dies is started again (at most 5 times); the agent notices it lost the
       world, waits for it and runs the broken episode again from its start. -->
  <node pkg="sar_sim" exec="sim_node" name="sar_sim" output="screen" unless="$(eval '$(var robots) > 1')"
        respawn="true" respawn_delay="2.0" respawn_max_retries="5">
    <param from="$(find-pkg-share sar_sim)/config/sim.yaml"/>
  </node>
  <!-- Several robots: one simulator per namespace, none on /clock (one clock cannot come from N
       worlds); a lost one costs its round, which the others run again. -->
  <group if="$(eval '$(var robots) > 1')">
    <push_ros_namespace namespace="robot0"/>
    <node pkg="sar_sim" exec="sim_node" name="sar_sim" output="screen"
          respawn="true" respawn_delay="2.0" respawn_max_retries="5">
      <param from="$(find-pkg-share sar_sim)/config/sim.yaml"/>
      <param name="publish_clock" value="false"/>
    </node>
  </group>
  <group if="$(eval '$(var robots) > 1')">
    <push_ros_namespace namespace="robot1"/>
    <node pkg="sar_sim" exec="sim_node" name="sar_sim" output="screen"
          respawn="true" respawn_delay="2.0" respawn_max_retries="5">
      <param from="$(find-pkg-share sar_sim)/config/sim.yaml"/>
      <param name="publish_clock" value="false"/>
    </node>
  </group>
  <group if="$(eval '$(var robots) > 2')">
    <push_ros_namespace namespace="robot2"/>
    <node pkg="sar_sim" exec="sim_node" name="sar_sim" output="screen"
          respawn="true" respawn_delay="2.0" respawn_max_retries="5">
      <param from="$(find-pkg-share sar_sim)/config/sim.yaml"/>
      <param name="publish_clock" value="false"/>
    </node>
  </group>
  <group if="$(eval '$(var robots) > 3')">
    <push_ros_namespace namespace="robot3"/>
    <node pkg="sar_sim" exec="sim_node" name="sar_sim" output="screen"
          respawn="true" respawn_delay="2.0" respawn_max_retries="5">
      <param from="$(find-pkg-share sar_sim)/config/sim.yaml"/>
      <param name="publish_clock" value="false"/>
    </node>
  </group>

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
    <param name="robots"
           value="$(eval '&quot;,&quot;.join(&quot;/robot%d&quot; % i for i in range($(var robots))) if $(var robots) &gt; 1 else &quot;&quot;')"/>
    <param name="use_sim_time" value="$(eval '$(var robots) == 1')"/>
  </node>
</launch>
