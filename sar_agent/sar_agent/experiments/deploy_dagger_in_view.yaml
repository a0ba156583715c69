# Experiment deploy_dagger_in_view. Reproduce: launch_scripts/paper_protocol.sh deploy_dagger_in_view runs/deploy_dagger_in_view
tested: 'deploy (trained as the experiment deploy_dagger) with the planner labels kept only on steps whose frame shows the victim (the baseline controller detector); the other steps learn from the TD loss alone, the planner still taking steps with chance 0.5 falling to 0 at episode 300'
outcome: 'no better than deploy over seeds: three seeds greedy through ROS, validation means 66.7 % paper, 60.8 % swapped, 60.8 % anywhere (deploy, three seeds: 70.0, 63.3, 69.2 %), test means 60.0, 62.5, 69.2 % (deploy: 72.5, 62.5, 75.8 %); seed 0 alone led (77.5, 75, 77.5 % validation); training 97.8-98.5 % successful'
measured: '2026-12-20, 1a9536b'
parent: deploy
changes:
  teacher_labels_in_view: true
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
  teacher_labels_in_view: true
  teacher_mix: 0.5
  teacher_mix_episodes: 300
  teacher_escape: false
