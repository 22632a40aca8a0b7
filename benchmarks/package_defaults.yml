# No settings for any env: every id falls back to "default:", so FRIQ gets the package defaults (the env alone).
# For benchmarks/defaults_elsewhere.py; the step budgets are benchmarks/run.py's.
default:
  n_timesteps: !!float 1e5
  policy: 'FiveRuleBase'
