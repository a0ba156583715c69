# Experiment strong_dr_wide. Reproduce: launch_scripts/paper_protocol.sh strong_dr_wide runs/strong_dr_wide
tested: 'strong_dr trained with wider randomization, train_wide (light 0.55-1.4, noise up to 6, latency up to 0.3 s, walls up to 0.8 of the way to grey)'
outcome: 'no gain on the shifts: seed 0 82.5 % nominal, grey_walls 7.5 %, dim_light 60 %, side_light 75 %, pixel_noise 80 %, latency 62.5 % (40 arenas)'
measured: 2026-12-17, 530f776
parent: strong_dr
changes:
  randomization: train_wide
learner:
  image_shape: [39, 52, 3]
  frame_stack: 2
  num_actions: 5
  gamma: 0.9
  learning_rate: 0.00025
  adam_eps: 0.00015
  batch_size: 32
  buffer_size: 50000
  learning_starts: 1000
  train_frequency: 4
  target_update_interval: 1000
  double_q: true
  dueling: true
  n_step: 3
  loss: huber
  max_grad_norm: 10.0
  reward_scale: 0.1
  step_cost: 0.0
  stall_penalty: 2.0
  epsilon_start: 1.0
  epsilon_end: 0.1
  episodes_per_part: 50
  epsilon_decay_episodes: 25
  torch_threads: 1
  async_update: true
  augment_shift: 0
  validation_episodes: 0
  validation_from_part: 1
  randomization: train_wide
  layout: ''
  aux_weight: 0.0
  encoder: small
  memory_size: 0
  sequence_length: 8
  burn_in: 4
  demo_episodes: 0
  demo_margin: 0.8
  demo_weight: 1.0
  demo_pretrain_steps: 0
  teacher: baseline
  teacher_labels: false
  teacher_labels_in_view: false
  teacher_mix: 0.0
  teacher_mix_episodes: 0
  teacher_escape: false
