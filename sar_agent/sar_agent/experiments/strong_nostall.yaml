# Experiment strong_nostall. Reproduce: launch_scripts/paper_protocol.sh strong_nostall runs/strong_nostall
tested: strong without its learner-side cost for stuck steps (stall_penalty 0)
outcome: 'worse: 78.3 % mean over seeds 0-5 on the 40 arenas (77.2 % pooled on 100) against strong''s 82.1 % (85.2
  %); strong kept the cost'
measured: 2026-12-14, 0ac5eab
parent: strong
changes:
  stall_penalty: 0.0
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
  stall_penalty: 0.0
  epsilon_start: 1.0
  epsilon_end: 0.1
  episodes_per_part: 50
  epsilon_decay_episodes: 25
  torch_threads: 1
  async_update: true
  augment_shift: 0
  validation_episodes: 0
  validation_from_part: 1
  randomization: ''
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
