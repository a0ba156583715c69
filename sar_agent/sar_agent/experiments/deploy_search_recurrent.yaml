# Experiment deploy_search_recurrent. Reproduce: launch_scripts/paper_protocol.sh deploy_search_recurrent runs/deploy_search_recurrent
tested: 'deploy_search with a recurrent Q-network (a 128-unit GRU between the encoder and the heads, R2D2 burn-in; 4 sequences of 8 steps after 4 burn-in steps), the search teacher labels on every learned step of a sequence: a student with a memory of where it has looked'
outcome: 'stopped, not evaluated: seed 0 through ROS to episode 289 of 400, its training success fell part by part once the teacher took fewer steps (parts 4-6: 96 %, 92 %, 82 %; 216, 330, 492 steps on average) where deploy_search held 100 % (124-241 steps); seeds 1 and 2 stopped at episodes 160 and 158 for the cores; inconclusive, resumable'
measured: '2026-12-20, d1a09b2'
parent: deploy_search
changes:
  batch_size: 4
  memory_size: 128
learner:
  image_shape: [39, 52, 3]
  frame_stack: 4
  num_actions: 5
  gamma: 0.9
  learning_rate: 0.00025
  adam_eps: 0.00015
  batch_size: 4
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
  memory_size: 128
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
