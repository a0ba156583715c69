# Experiment deploy_demos. Reproduce: launch_scripts/paper_protocol.sh deploy_demos runs/deploy_demos
tested: 'strong_nature on the anywhere layout, its first 50 episodes driven by the baseline controller and kept in replay with a large-margin loss (DQfD), 3000 pre-training steps, epsilon 0.3 -> 0.05 per part'
outcome: 'worse than its teacher: seed 0 greedy 20 % paper, 20 % swapped on the 40 validation arenas (the baseline controller: 52.5 %, 65 %); training 71.5 % successful, 226 970 env steps'
measured: 2026-12-19, 373ebd8
parent: strong_nature
changes:
  epsilon_start: 0.3
  epsilon_end: 0.05
  layout: anywhere
  demo_episodes: 50
  demo_pretrain_steps: 3000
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
  epsilon_start: 0.3
  epsilon_end: 0.05
  episodes_per_part: 50
  epsilon_decay_episodes: 25
  torch_threads: 1
  async_update: true
  augment_shift: 0
  validation_episodes: 0
  validation_from_part: 1
  randomization: ''
  layout: anywhere
  aux_weight: 0.0
  encoder: nature
  memory_size: 0
  sequence_length: 8
  burn_in: 4
  demo_episodes: 50
  demo_margin: 0.8
  demo_weight: 1.0
  demo_pretrain_steps: 3000
  teacher: baseline
  teacher_labels: false
  teacher_labels_in_view: false
  teacher_mix: 0.0
  teacher_mix_episodes: 0
  teacher_escape: false
