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
  averaging_start: 0.75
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
  learning_rate: lin_0.5041144867323546
  gamma: 0.9921348285151206
  replay: true
  batch_size: 8
  n_steps: 8
  exploration_initial_eps: 0.007424121854878802
  exploration_final_eps: 0.007424121854878802
  policy_kwargs: '{"state_cores": [[-3.141592653589793, -2.6179938779914944, -2.0943951023931957,
    -1.5707963267948966, -1.0471975511965979, -0.5235987755982991, 0.0, 0.5235987755982987,
    1.0471975511965974, 1.5707963267948966, 2.094395102393195, 2.617993877991494,
    3.141592653589793], [-3.141592653589793, -2.6179938779914944, -2.0943951023931957,
    -1.5707963267948966, -1.0471975511965979, -0.5235987755982991, 0.0, 0.5235987755982987,
    1.0471975511965974, 1.5707963267948966, 2.094395102393195, 2.617993877991494,
    3.141592653589793], [-6.464338394483307, -5.171470715586645, -3.8786030366899844,
    -2.585735357793323, -1.2928676788966618, -8.881784197001252e-16, 1.2928676788966609,
    2.5857353577933226, 3.8786030366899835, 5.171470715586644, 6.464338394483307],
    [-8.916266957531914, -7.1330135660255305, -5.349760174519148, -3.566506783012766,
    -1.783253391506383, 0.0, 1.7832533915063813, 3.5665067830127644, 5.349760174519147,
    7.133013566025529, 8.916266957531914]], "scaling": ["ruspini", "ruspini", "ruspini",
    "ruspini", 100.0], "q_init": 0.0, "neighbourhood": 1, "lam": 1.9309749870033004,
    "answer_interpolation": {"neighbourhood": None}}'
  learning_rate_fraction: 0.9834746093861149
Pendulum-v1:
  n_timesteps: 50000.0
  policy: FiveRuleBase
  env_wrapper:
  - sb3_friq.wrappers.CosSinToAngle:
      pairs:
      - - 0
        - 1
  learning_rate: lin_0.5143874463542203
  gamma: 0.988478388427446
  replay: true
  batch_size: 16
  n_steps: 3
  target_update_interval: 500
  exploration_initial_eps: 0.08877551645771259
  exploration_final_eps: 0.08877551645771259
  policy_kwargs: dict( state_cores=14, action_cores=[-2.0, 0.0, 2.0], q_init=0.0,
    lam=4.314494495664899)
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
