# Experiment deploy_escape. Reproduce: launch_scripts/paper_protocol.sh deploy_escape runs/deploy_escape
tested: 'deploy with teacher_escape: where the robot did not move over its last step, the planner labels (and, on its share of the steps, takes) a turn on the spot; pressed against a box the planner had labelled an arc its kinematics saw make progress, and half the greedy failures of deploy were a robot pushing against a box'
outcome: 'worse than deploy: three seeds greedy through ROS, validation means 68.3 % paper, 42.5 % swapped, 65.8 % anywhere (deploy: 70.0, 63.3, 69.2 %), grey_walls 80.0 % over two seeds (deploy: 67.5 %); test split not run; training 97.8-99.5 % successful'
measured: '2026-12-20, d1a09b2'
parent: deploy
changes:
  teacher_escape: true
learner:
  image_shape: [39, 52, 3]
  frame_stack: 4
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
  demo_episodes: 0
  demo_margin: 0.8
  demo_weight: 3.0
  demo_pretrain_steps: 0
  teacher: planner
  teacher_labels: true
  teacher_labels_in_view: false
  teacher_mix: 0.5
  teacher_mix_episodes: 300
  teacher_escape: true
