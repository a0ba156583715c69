# Experiment deploy_search. Reproduce: launch_scripts/paper_protocol.sh deploy_search runs/deploy_search
tested: 'deploy taught by the search teacher instead of the planner: the true map of boxes, but the victim only once it is in sight (field of view, 1.5 m, no box on the line, or the frame detector), a look around at the start and a frontier search over the floor not yet seen until then'
outcome: 'a draw with deploy: three seeds greedy through ROS, validation means 70.0 % paper, 68.3 % swapped, 73.3 % anywhere, 68.3 % grey_walls (deploy: 70.0, 63.3, 69.2, 67.5 %), test means 65.8, 73.3, 74.2, 59.2 % (deploy: 72.5, 62.5, 75.8, 64.2 %); seed spreads 10-20 points; training 98.5-98.8 % successful'
measured: '2026-12-20, d1a09b2'
parent: deploy
changes:
  teacher: search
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
  teacher: search
  teacher_labels: true
  teacher_labels_in_view: false
  teacher_mix: 0.5
  teacher_mix_episodes: 300
  teacher_escape: false
