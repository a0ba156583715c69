# Experiment strong_nstep5. Reproduce: launch_scripts/paper_protocol.sh strong_nstep5 runs/strong_nstep5
tested: strong_nostall on 5-step returns instead of 3
outcome: 'worse: 62.5 % (seed 1) against 72.5 %'
measured: 2026-12-14, 7275835
parent: strong_nostall
changes:
  n_step: 5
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
  n_step: 5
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
