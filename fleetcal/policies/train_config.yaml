# Training configuration of the shipped RL calibration policy.
# `runner` is passed unchanged to rsl-rl 5.5.1's OnPolicyRunner (its own format: `class_name`
# picks each class, everything else is that class's keyword arguments; a typo raises).
# `pretrain` and `training` are fleetcal's: the behaviour-cloning warm start and the run size.
runner:
  num_steps_per_env: 40          # one full 40-iteration episode per cell per PPO iteration
  save_interval: 50
  check_for_nan: true
  obs_groups:
    actor: [policy]              # the deployed actor sees only the arm's own observation
    critic: [critic]             # the critic also sees the privileged truth
  algorithm:
    class_name: rsl_rl.algorithms:PPO
    num_learning_epochs: 5
    num_mini_batches: 4
    clip_param: 0.2
    gamma: 0.98
    lam: 0.95
    value_loss_coef: 1.0
    entropy_coef: 0.0            # exploration noise costs accuracy: do not reward it
    learning_rate: 3.0e-4
    max_grad_norm: 1.0
    schedule: adaptive
    desired_kl: 0.02             # 0.05-0.1 with gamma 0.9 moved the gains faster and made it worse
  actor:
    # a learnt per-slot gain on the damped GN step (gain_actor.py); starts as gain base_gain
    class_name: fleetcal.policies.gain_actor:GainMLPModel
    base_gain: 0.5
    max_delta: 0.4               # learnt gain bounded to 0.1-0.9: never overshoots a GN step
    hidden_dims: [128, 128]
    activation: elu
    obs_normalization: true      # fixed from the warm-start rollouts, then frozen (training.py)
    distribution_cfg:
      # action noise std = init_std x |GN step| per slot: exploring the gain (gain_actor.py)
      class_name: fleetcal.policies.gain_actor:RelativeGaussianDistribution
      init_std: 0.2
      min_std: 1.0e-4
      std_type: log
  critic:
    class_name: rsl_rl.models:MLPModel
    hidden_dims: [256, 128]
    activation: elu
    obs_normalization: true
pretrain:
  enabled: true
  teacher_gain: 0.5              # the iterative-Jacobian baseline's gain on the damped GN step
  clone_actor: false             # GainMLPModel starts equal to the teacher; true for MLPModel
  episodes_per_cell: 3
  exploration_std: 0.2           # teacher gain jitter (x |GN step|) so off-path states are seen
  epochs: 40
  batch_size: 256
  learning_rate: 1.0e-3
training:
  cells: 6
  iterations: 120
  episode_offset: 1000000        # training worlds never coincide with evaluation episodes
  init_at_random_ep_len: false
