# Experiment paper_gamma08. Reproduce: launch_scripts/paper_protocol.sh paper_gamma08 runs/paper_gamma08
tested: the paper's DQN at gamma 0.8
outcome: 'within noise: 50.0 % over seeds 0-3 on 40 arenas (55.8 % on 100) against 51.2 % (52.0 %) at 0.9'
measured: 2026-12-14, 7275835
parent: paper
changes:
  gamma: 0.8
learner:
  image_shape: [39, 52, 3]
  frame_stack: 1
  num_actions: 5
  gamma: 0.8
  learning_rate: 0.00025
  adam_eps: 1.0e-08
  batch_size: 32
  buffer_size: 50000
  learning_starts: 1000
  train_frequency: 4
  target_update_interval: 1000
  double_q: false
  dueling: false
  n_step: 1
  loss: mse
  max_grad_norm: null
  reward_scale: 1.0
  step_cost: 0.0
  stall_penalty: 0.0
  epsilon_start: 1.0
  epsilon_end: 0.1
  episodes_per_part: 50
  epsilon_decay_episodes: 25
  torch_threads: 1
  async_update: false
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
