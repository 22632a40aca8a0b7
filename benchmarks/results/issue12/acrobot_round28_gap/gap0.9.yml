# The Acrobot-v1 entry of sb3_friq/hyperparams/friq.yml with advantage learning, action_gap=0.9 (issue 12,
# twenty-eighth round): the replayed target loses action_gap * (max_u Q(s, u) - Q(s, a)).
Acrobot-v1:
  n_timesteps: !!float 1e5
  policy: 'FiveRuleBase'
  env_wrapper:
    - sb3_friq.wrappers.CosSinToAngle:
        pairs: [[0, 1], [2, 3]]
  learning_rate: lin_0.5
  gamma: 0.99
  replay: True
  buffer_size: 10000
  batch_size: 8
  n_steps: 8
  exploration_initial_eps: 0.0
  exploration_final_eps: 0.0
  action_gap: 0.9
  policy_kwargs: "dict(
    state_cores=[np.linspace(-np.pi, np.pi, 13).tolist(), np.linspace(-np.pi, np.pi, 13).tolist(),
                 np.linspace(-6.0, 6.0, 13).tolist(), np.linspace(-12.0, 12.0, 13).tolist()],
    scaling=['ruspini'] * 4 + [100.0],
    q_init=0.0,
    neighbourhood=1,
    lam=2.0,
    answer_interpolation=dict(neighbourhood=None))"
