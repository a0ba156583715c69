# Default parameters of sim_node (ros2 run sar_sim sim_node --ros-args --params-file <this file>).
sar_sim:
  ros__parameters:
    seed: 0
    arena_index: -1
    mode: lockstep
    control_period: 0.5
    real_time_factor: 1.0
    camera_hz: 10.0
    command_poll_period: 0.005
    publish_clock: true  # false with several simulators on one graph (one /clock cannot come from N worlds)
    image_width: 52
    image_height: 39
    horizontal_fov: 0.84
    num_obstacles: 20
    physics_hz: 120
    dynamic_obstacles: false
    distinct_wall_colours: true
    # Layout, named randomization and evaluation shift for the next resets (the agent sets them);
    # '' = the paper's layout, no randomization, no shift.
    layout: ""
    randomization: ""
    shift: ""
    # Domain randomization, drawn per arena from its own seed stream; these defaults are off.
    randomize:
      light_direction_jitter: 0.0
      ambient_scale: [1.0, 1.0]
      diffuse_scale: [1.0, 1.0]
      colour_jitter: 0.0
      render_scales: [1]
      blur_sigma: [0.0, 0.0]
      brightness_jitter: 0.0
      contrast_jitter: 0.0
      pixel_noise: [0.0, 0.0]
      latency: [0.0, 0.0]
      wheel_noise: 0.0
      wall_desaturation: [0.0, 0.0]
      wall_shuffle: 0.0
