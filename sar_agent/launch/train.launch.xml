<!-- sar node graph for a full ROS 2 install (colcon build; ros2 launch sar_agent train.launch.xml).
     The same graph without `launch`: launch_scripts/sar_launch.py. -->
<launch>
  <arg name="mode" default="train" description="train | eval | random"/>
  <arg name="preset" default="paper" description="paper | strong | strong_dr (strong trained with domain randomization) | strong_validated (strong plus model selection, best.pt) | strong_augmented (strong on randomly shifted minibatches) | strong_slack (strong with a learner-side cost per step) | strong_nstep5 (strong on 5-step returns) | strong_nostall (strong without its learner-side cost for steps that left the robot stuck) (earlier variants: paper_gamma099 | strong_gamma099 | strong_single | strong_stacked | strong_4frames)"/>
  <arg name="episodes" default="400"/>
  <arg name="eval_episodes" default="40"/>
  <arg name="output_dir" default="runs/default"/>
  <arg name="seed" default="0"/>
  <!-- DDS stays on this host; widen it for a real robot (see README). -->
  <set_env name="ROS_AUTOMATIC_DISCOVERY_RANGE" value="LOCALHOST"/>

  <node pkg="sar_sim" exec="sim_node" name="sar_sim" output="screen">
    <param from="$(find-pkg-share sar_sim)/config/sim.yaml"/>
  </node>

  <node pkg="sar_agent" exec="agent_node" name="sar_agent" output="screen">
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
