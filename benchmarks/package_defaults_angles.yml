# The package defaults on the angle instead of its cosine and sine: each entry only wraps the env with
# sb3_friq.wrappers.CosSinToAngle, every FRIQ argument stays the package default (issue 12, twenty-sixth round: what an
# automatic detection of (cos, sin) pairs would give; benchmarks/defaults_elsewhere.py --conf). The step budgets are
# benchmarks/run.py's.
default:
  n_timesteps: !!float 1e5
  policy: 'FiveRuleBase'

Acrobot-v1:
  n_timesteps: !!float 1e5
  policy: 'FiveRuleBase'
  env_wrapper:
    - sb3_friq.wrappers.CosSinToAngle:
        pairs: [[0, 1], [2, 3]]

Pendulum-v1:
  n_timesteps: !!float 5e4
  policy: 'FiveRuleBase'
  env_wrapper:
    - sb3_friq.wrappers.CosSinToAngle:
        pairs: [[0, 1]]
