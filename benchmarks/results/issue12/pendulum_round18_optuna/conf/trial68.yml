# friq.yml, Pendulum-v1 as trial 68 of friq_Pendulum-v1 ran it (value -141.21)
default:
  n_timesteps: 100000.0
  policy: FiveRuleBase
CartPole-v1:
  n_timesteps: 50000.0
  policy: FiveRuleBase
  learning_rate: lin_0.5
  learning_rate_fraction: 0.75
  averaging_start: 0.25
  gamma: 0.95
  policy_kwargs: dict( state_cores=[[-2.4, -0.8, 0.0, 0.8, 2.4], [-2.0, -0.5, 0.0,
    0.5, 2.0], [-0.21, -0.1, -0.04, 0.0, 0.04, 0.1, 0.21], [-2.0, -1.0, -0.3, 0.0,
    0.3, 1.0, 2.0]], scaling=['ruspini', 'ruspini', 'ruspini', 'ruspini', 100.0],
    q_init=20.0)
MountainCar-v0:
  n_timesteps: 120000.0
  policy: FiveRuleBase
  learning_rate: lin_0.5
  gamma: 1.0
  replay: true
  batch_size: 32
  target_update_interval: 500
  exploration_initial_eps: 0.0
  exploration_final_eps: 0.0
  policy_kwargs: dict( state_cores=[np.linspace(-1.2, 0.6, 25).tolist(), np.linspace(-0.07,
    0.07, 25).tolist()], scaling=['ruspini', 'ruspini', 100.0], q_init=0.0, neighbourhood=1,
    lam=2.0, nearest_rules=9)
Acrobot-v1:
  n_timesteps: 100000.0
  policy: FiveRuleBase
  env_wrapper:
  - sb3_friq.wrappers.CosSinToAngle:
      pairs:
      - - 0
        - 1
      - - 2
        - 3
  learning_rate: lin_0.5
  gamma: 0.99
  replay: true
  batch_size: 8
  n_steps: 8
  exploration_initial_eps: 0.0
  exploration_final_eps: 0.0
  policy_kwargs: dict( state_cores=[np.linspace(-np.pi, np.pi, 13).tolist(), np.linspace(-np.pi,
    np.pi, 13).tolist(), np.linspace(-6.0, 6.0, 13).tolist(), np.linspace(-12.0, 12.0,
    13).tolist()], scaling=['ruspini'] * 4 + [100.0], q_init=0.0, neighbourhood=1,
    lam=2.0, answer_interpolation=dict(neighbourhood=None))
Pendulum-v1:
  n_timesteps: 50000.0
  policy: FiveRuleBase
  env_wrapper:
  - sb3_friq.wrappers.CosSinToAngle:
      pairs:
      - - 0
        - 1
  learning_rate: lin_0.957601286881571
  gamma: 0.976254844850207
  replay: true
  batch_size: 128
  n_steps: 3
  target_update_interval: 500
  exploration_initial_eps: 0.126809894225912
  exploration_final_eps: 0.07179648945442077
  policy_kwargs:
    state_cores: 15
    q_init: 0.0
    lam: 3.314864275735669
    action_cores:
    - -2.0
    - 0.0
    - 2.0
  exploration_fraction: 0.2736953415332219
  averaging_start: null
MountainCarContinuous-v0:
  n_timesteps: 50000.0
  policy: FiveRuleBase
  learning_rate: lin_0.5
  gamma: 0.99
  replay: true
  batch_size: 32
  exploration_initial_eps: 0.0
  exploration_final_eps: 0.0
  policy_kwargs: dict( state_cores=[np.linspace(-1.2, 0.6, 9).tolist(), np.linspace(-0.07,
    0.07, 9).tolist()], action_cores=[-1.0, 0.0, 1.0], scaling=['ruspini', 'ruspini',
    100.0], q_init=100.0, neighbourhood=1)
sb3_friq/CartPolePaper-v0:
  n_timesteps: 150000.0
  policy: FiveRuleBase
  env_kwargs:
    initial_state: martin
    quantize: three_s1
  learning_rate: 0.3
  gamma: 1.0
  exploration_initial_eps: 0.0
  exploration_final_eps: 0.0
  policy_kwargs: paper_policy_kwargs()
