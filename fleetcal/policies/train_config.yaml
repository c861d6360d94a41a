# Training configuration of the shipped policy: it steers the elasto-geometric EKF with its
# 40-batch re-solve window and a fading memory of 0.15 per update (mhe_fading). Its "forget
# now" output is fitted to paired constant-forget rollouts first (training.imitation,
# forget_imitation.py); PPO fine-tuning from there lost on validation (model card), so the
# shipped run stops after the fit (iterations: 0; --iterations N fine-tunes with PPO).
# `runner` is passed unchanged to rsl-rl's OnPolicyRunner (its own format: `class_name` picks
# each class, everything else is that class's keyword arguments; a typo raises).
# `training`, `reward` and `regimes` are fleetcal's (training.py, regimes.RegimeRanges).
runner:
  num_steps_per_env: 24
  save_interval: 50              # native model_<it>.pt in log_dir (also one per guard chunk)
  check_for_nan: true
  obs_groups:
    actor: [policy]              # the deployed actor sees only the arm's own observation
    critic: [critic]             # the critic also sees the privileged truth of its cell
  algorithm:
    class_name: rsl_rl.algorithms:PPO
    num_learning_epochs: 5
    num_mini_batches: 4
    clip_param: 0.2
    gamma: 0.95
    lam: 0.95
    value_loss_coef: 1.0
    entropy_coef: 0.0
    learning_rate: 3.0e-4
    max_grad_norm: 1.0
    schedule: adaptive
    desired_kl: 0.02
  actor:
    class_name: fleetcal.policies.steering_actor:SteeringMLPModel   # mean action 0 = default EKF
    hidden_dims: [64, 64]
    activation: elu
    obs_normalization: true      # fixed from the baseline rollout, then frozen (training.py)
    distribution_cfg:
      class_name: rsl_rl.modules.distribution:GaussianDistribution
      init_std: 0.1               # a third of rsl-rl's usual: the fine-tune strays less (model card)
      std_type: log
  critic:
    class_name: rsl_rl.models:MLPModel
    hidden_dims: [128, 128]
    activation: elu
    obs_normalization: true
training:
  arms_per_cell: [1, 1, 1, 1, 1, 1, 2, 2, 2, 3, 3, 4]   # 22 arms; each reset draws a new regime
  seed: 0                        # the shipped policy's training seed (--seed overrides)
  iterations: 0                  # PPO iterations after the fit: the shipped policy is the fit alone
  max_wall_s: 1140               # the budget: 19 min wall, then export
  guard_every: 10                # divergence-guard check and native checkpoint every N its
  collapse_drop: 0.1             # roll back when the mean return falls this far below the median
                                 # (time_weighted returns are ~ -0.1; the shipped run's largest
                                 # chunk-to-median drop was 0.028)
  baseline_steps: 100             # the longest horizon: the default EKF's return is logged
  episode_offset: 5000000        # training worlds never coincide with evaluation episodes
  neighbours: true
  cell_critic: true
  estimator: mhe_fading          # the filter steered: ekf, ekf_elastic, mhe_elastic, mhe_fading
  imitation:                     # the supervised warm start (forget_imitation.ImitationConfig)
    forgets: [0.0, 0.07, 0.15, 0.25]   # one paired constant-forget rollout each
    steps: 3000                  # env steps per rollout (about 500 episodes of 22 arms)
    horizon: 20                  # a sample's cost: mean error over the next 20 updates
    action_cost: 0.05            # departures from the base must pay for themselves
    workers: 2                   # processes for the rollouts
reward:
  kind: time_weighted            # -E_k+1 / E_0 / K per update: the return is -E_T / E_0
  action_cost: 0.005
regimes:
  horizon: [40, 100]             # long episodes: fewer world builds per sample
