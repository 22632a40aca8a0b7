# FRIQ hyperparameters in rl_zoo3 format, shipped inside the package (sb3_friq/hyperparams/friq.yml), for
#   python -m sb3_friq.zoo train --algo friq --env <id>        (this file is the default --conf-file)
# and for benchmarks/run.py. Keys go to sb3_friq.FRIQ; policy_kwargs strings are evaluated by rl_zoo3 (they may
# use LinearSchedule, paper_policy_kwargs and np, see sb3_friq/zoo.py); "lin_0.5" is alpha decaying linearly
# from 0.5 to 0. "scaling" has one entry per state dimension, then the action: a factor of 100 on the action
# antecedent keeps neighbouring action cores from interpolating into each other. q_init is the initial
# consequent: 1 / (1 - gamma) for +1-per-step rewards and 0 for -1-per-step rewards are both optimistic, which
# drives systematic exploration (so epsilon is 0 where that is enough).

# Any environment not listed: package defaults (5 cores per state dimension, or more where a full grid stays within
# 1,250 rules, as on 2-D tasks; placed on data for unbounded ones).
default:
  n_timesteps: !!float 1e5
  policy: 'FiveRuleBase'

# Mirrors sb3_friq.presets.preset("CartPole-v1") (tests/test_zoo.py checks it): since issue 12's twenty-third round,
# the package defaults (1250 rules on a random rollout's quantiles, q_init 100, alpha 0.5 decaying to 0, replacing
# Q(0.9) traces) with the consequents averaged from a tenth of learn() on (held-out seeds 0-4 and 320-339: 18 of 25
# runs never dropped below 475 after first reaching it, against 14 for the hand-placed 2450-rule entry this replaced,
# which is preset("CartPole-v1", hand_placed=True); benchmarks/RESULTS.md).
CartPole-v1:
  n_timesteps: !!float 5e4
  policy: 'FiveRuleBase'
  averaging_start: 0.1

# 13 x 13 cores over the position and velocity bounds, 3 actions: 507 rules until the twelfth round (25 x 25 now, the
# last lines here; issue 12: tuning seeds 100-105 ended at
# -138.0 in the mean against -155.9 for the earlier 9 x 9 grid; benchmarks/sweep.py, benchmarks/RESULTS.md).
# Experience replay, minibatches of 32 from SB3's buffer at every step (issue 12, fifth round: tuning seeds 100-102
# ended at -124.2 in the mean against -139.9 online, 100-105 at -128.8 against -138.0; batches of 8 on 100-102: -128.5).
# gamma 1: the reward is -1 per step until the goal, so the evaluated (undiscounted) return is minus the episode length
# and the task a shortest path; gamma 0.99 values a 100- and a 120-step path from the start at -63.4 and -70.1, a
# difference of 6.7 instead of 20 (issue 12, sixth round: tuning seeds 100-105 ended at -118.1 in the mean against
# -128.8 with gamma 0.99, 4 of 6 seeds higher, every seed within -105.7 ... -129.7; gamma 0.999 on 100-102: -143.3,
# seed 102 at -200; evaluation seeds 0-4: -121.1 +- 5.3 against -128.2 +- 13.0). Nothing contracts the updates at
# gamma 1: with two minibatches per step (gradient_steps: 2) the consequents diverged (benchmarks/q_range.py).
# 25 x 25 cores (1875 rules) with each conclusion a smooth blend of the 3 x 3 x 3 rules around the observation
# (neighbourhood=1, Shepard power lam=2 instead of 3 over every rule; issue 12, twelfth round, as the acrobot's): tuning
# seeds 100-105 ended at -106.3 in the mean against -118.1 (every seed higher, 5 of 6 at >= -110); the same window on the
# 13 x 13 grid: -115.2 against -115.4 on 100-102. The lines above ran on 13 x 13 with lam 3 over every rule.
# nearest_rules=9 (issue 12, thirteenth round): learning on the full grid is the same (the window acts there); a reduced
# rule base, which is no full grid, answers from the 9 rules nearest each state-action pair instead of from every rule
# with lam 2 (python benchmarks/gym_reduction.py --env MountainCar-v0 --settings yml --max-candidates 0 --least-used
# --validation-episodes 30 on tuning seed 100: 1875 -> 39 rules at 0.6 % lower on held-out episodes; k = 4: 57 rules at
# 4.0 % lower; see benchmarks/RESULTS.md for the evaluation seeds).
# A target rule base copied every 500 steps (issue 12, seventeenth round; the seventh round's every 1,000 steps on the
# 13 x 13 grid without the window had ended 38 lower on seed 100): tuning seeds 100-105, plainly and with 3 perturbation
# draws (benchmarks/run.py --perturb 1e-6), -105.40 in the mean of the 24 seed-runs against -108.72, 19 higher, 5 lower,
# 4 of 24 below -110 against 7. One perturbed evaluation run of the entry had diverged (sixteenth round).
# The greedy answers from the mean of the consequents over the last quarter of learn() (averaging_start: 0.75; issue
# 12, nineteenth round; the ninth round's mean on the 13 x 13 grid without the window had been no higher): tuning
# seeds 100-105, plainly and with 3 draws, -102.89 in the mean of the 24 seed-runs against -105.40, 21 higher, 2 below
# -110 (the last half, 0.5: -103.97); evaluation seeds 0-4, plainly and with 3 draws: -100.88 against -104.51, 19 of
# 20 higher, every seed at >= -110 in all 4 runs (before: 2 of 4), worst -107.60.
MountainCar-v0:
  n_timesteps: !!float 1.2e5
  policy: 'FiveRuleBase'
  learning_rate: lin_0.5
  gamma: 1.0
  replay: True
  batch_size: 32
  target_update_interval: 500
  averaging_start: 0.75
  exploration_initial_eps: 0.0
  exploration_final_eps: 0.0
  policy_kwargs: "dict(
    state_cores=[np.linspace(-1.2, 0.6, 25).tolist(), np.linspace(-0.07, 0.07, 25).tolist()],
    scaling=['ruspini', 'ruspini', 100.0],
    q_init=0.0,
    neighbourhood=1,
    lam=2.0,
    nearest_rules=9)"

# The link angles instead of their cosines and sines (sb3_friq.wrappers.CosSinToAngle: the observation becomes
# theta1, theta2, dtheta1, dtheta2), 3 actions; 7 cores each (7203 rules) until the twelfth round, 13 now (the last
# lines here). The rounds before it below ran on the 7^4 grid with lam 5. (On the raw cos/sin observation with
# 3 cores per cos/sin the greedy policy never swung up within 100k steps in brief trials.) neighbourhood=1: each
# conclusion from the 3^4 x 3 rules around the observation only (issue 12, fourth round: tuning seeds 100-102 ended at
# -198.1 in the mean against -299.7 with every rule weighing in; benchmarks/sweep.py, benchmarks/RESULTS.md).
# Experience replay, minibatches of 8 at every step (issue 12, fifth round: tuning seeds 100-105 ended at -159.3 in
# the mean against -198.1 online on seeds 100-102; batches of 32 on 100-102: -173.8, at twice the time).
# gamma 0.99 (issue 12, sixth round: gamma 0.999 ended at -150.2 in the mean against -159.3 on tuning seeds 100-105, 4
# of 6 higher, but at -174.5 against -161.0 on evaluation seeds 0-4, 4 of 5 lower: not kept; gamma 1: -157.8 on 100-105).
# Eight-step returns from the replay buffer (issue 12, seventh round: tuning seeds 100-105 ended at -152.0 in the mean
# against -159.3 with one-step targets, 5 of 6 higher but seed 102 60.7 lower; three steps on 100-102: -168.6).
# 13 cores per dimension (85683 rules) and Shepard power lam=2 within the window (issue 12, twelfth round): with the
# default lam (5) a conclusion is nearly its nearest rule's value, with lam 2 a smooth blend of the window's rules, which
# generalises between cores and lets a finer grid learn within the budget. Tuning seeds 100-105 ended at -92.0 in the
# mean against -152.0 (every seed higher); lam 2 on the 7^4 grid: -131.8, on 9^4: -96.2; lam 1 and 3 lower on 100-102.
# answer_interpolation=dict(neighbourhood=None) (issue 12, fifteenth round): the rules learn within the window as above
# (bit for bit), and the greedy answers (predict, evaluations) come from exact FIVE over every rule with the same lam 2.
# python benchmarks/interpolation_swap.py --env Acrobot-v1 --seeds 100 ... 105 --every-rule --episodes 100: the same
# learnt rules returned -87.45 in the mean over 100 held-out episodes per seed against -93.54 from the window, every seed
# higher; the 7^4 window (neighbourhood 3) -90.84, lam 1.5 and 2.5 over every rule -90.37 and -91.28.
# benchmarks/acrobot_study.py (issue 12, twenty-second round): an Optuna study of this entry's neighbourhood, 29 trials
# scored on tuning seeds 100-102. Its best (trial 19: 11 velocity cores over +-6.46 and +-8.92, lam 1.93, gamma 0.9921,
# a constant epsilon of 0.0074) ended at -89.12 against -90.03 on seeds 100-105 and at -88.91 against -91.62 on
# evaluation seeds 0-4, but at -94.30 against -91.61 over the plain run and perturbation draws 1-3: not adopted.
# buffer_size 10,000, the last 10,000 transitions (issue 12, twenty-fifth round): an 8-step return from an old
# transition follows the greedy policy of its time, so a buffer holding the whole run pulls the targets towards early,
# worse policies. Tuning seeds 100-105 ended at -88.71 in the mean against -90.02 with every transition kept (20,000:
# -89.08, 50,000: -92.83); evaluation seeds 0-4 at -89.09 against -91.62 plainly, and at -89.73 against -91.61 over the
# plain run and perturbation draws 1-3 (20 seed-runs, 12 higher, 8 lower; a paired difference of +1.88 with a standard
# error of 2.25: adopted by the rule fixed before the runs, on weak evidence). Its rule bases reduce less well: 6 of
# 20 runs met the reduction goal against 12 of 18 for the entry before (benchmarks/RESULTS.md).
# Watkins's cut of the replayed returns (watkins_n_step=True, issue 12, twenty-sixth round): tuning seeds 100-105 ended at
# -188.54 (8 steps) and -327.74 (16 steps) against this entry's -88.71, lower on every seed: not adopted. Uncorrected
# 16-step returns (same round): -87.68 on tuning seeds 100-105 (5 steps -90.39, 12 steps -100.48), but -123.83 against
# -89.73 over evaluation seeds 0-4 and three perturbation draws, with three of 20 runs collapsing: not adopted.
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
  policy_kwargs: "dict(
    state_cores=[np.linspace(-np.pi, np.pi, 13).tolist(), np.linspace(-np.pi, np.pi, 13).tolist(),
                 np.linspace(-6.0, 6.0, 13).tolist(), np.linspace(-12.0, 12.0, 13).tolist()],
    scaling=['ruspini'] * 4 + [100.0],
    q_init=0.0,
    neighbourhood=1,
    lam=2.0,
    answer_interpolation=dict(neighbourhood=None))"

# The angle instead of its cosine and sine (sb3_friq.wrappers.CosSinToAngle: the observation becomes theta, theta_dot;
# most of a cos x sin grid is never visited), 13 x 9 cores, 1-D Box torque on 5 action cores: 585 rules (issue 12:
# tuning seeds 100-102 ended at -177 / -198 / -191 with replacing Q(0.9) traces against -458 / -279 / -257 for the
# earlier 5 x 5 x 7 cos/sin grid without traces; benchmarks/sweep.py, benchmarks/RESULTS.md). Experience replay with
# three-step returns, minibatches of 32 at every step (issue 12, seventh round: tuning seeds 100-105 ended at -154.0 in
# the mean against -200.1 with the replacing Q(0.9) traces, every seed higher; one-step replay in the fifth round: -210.5).
# A target rule base copied every 500 steps (issue 12, seventeenth round): under perturbations of at most 1e-6 in the
# initial consequents (benchmarks/run.py --perturb), some runs without it ended at -270 ... -600. Tuning
# seeds 100-105, plainly and with 6 draws: -161.1 in the mean of the 42 seed-runs against -172.8, 28 higher, 14 lower,
# worst -201.8 against -324.6 (every 200 steps -169.5 and every 1,000 -164.0 on 24 of them, against -165.6).
# Found by -optimize (issue 12, eighteenth round; the lines above describe the 13 x 9 grid with 5 action cores before it):
# python -m sb3_friq.zoo train --algo friq --env Pendulum-v1 -optimize --n-evaluations 5 --eval-episodes 20 --seed 100,
# 82 trials, the entry's nearest point of the sampler's space enqueued as trial 15 (benchmarks/study_trials.py
# --enqueue). Trial 43 (the study's best, -133.51 against trial 15's -154.41) is kept with its values unrounded: 14 x 14
# cores over the angle and velocity bounds, 3 action cores (-2, 0, 2), Shepard power 4.31, minibatches of 16, gamma
# 0.9885, alpha from 0.514 and a constant epsilon of 0.089 (588 rules). Tuning seeds 100-105, plainly and with 3
# perturbation draws (benchmarks/run.py --perturb 1e-6): -152.29 in the mean of the 24 seed-runs against -162.34, 23
# higher; trials 59 and 50, the next two of the study that run in under a minute: -153.24 and -152.62.
Pendulum-v1:
  n_timesteps: !!float 5e4
  policy: 'FiveRuleBase'
  env_wrapper:
    - sb3_friq.wrappers.CosSinToAngle:
        pairs: [[0, 1]]
  learning_rate: lin_0.5143874463542203
  gamma: 0.988478388427446
  replay: True
  batch_size: 16
  n_steps: 3
  target_update_interval: 500
  exploration_initial_eps: 0.08877551645771259
  exploration_final_eps: 0.08877551645771259
  policy_kwargs: "dict(
    state_cores=14,
    action_cores=[-2.0, 0.0, 2.0],
    q_init=0.0,
    lam=4.314494495664899)"

# 1-D Box force on 3 action cores, 9 x 9 state cores: 243 rules; q_init = 100 (the goal reward) is optimistic.
# neighbourhood=1 (issue 12, fourth round): tuning seeds 100-105 ended at 92.2 in the mean against 91.3 with every rule
# weighing in (4 of 6 seeds higher; benchmarks/sweep.py, benchmarks/RESULTS.md). Experience replay, minibatches of 32
# at every step (issue 12, fifth round: tuning seeds 100-105 ended at 93.1 in the mean against 92.2 online, 4 of 6
# seeds higher, all six within 92.6-93.4).
MountainCarContinuous-v0:
  n_timesteps: !!float 5e4
  policy: 'FiveRuleBase'
  learning_rate: lin_0.5
  gamma: 0.99
  replay: True
  batch_size: 32
  exploration_initial_eps: 0.0
  exploration_final_eps: 0.0
  policy_kwargs: "dict(
    state_cores=[np.linspace(-1.2, 0.6, 9).tolist(), np.linspace(-0.07, 0.07, 9).tolist()],
    action_cores=[-1.0, 0.0, 1.0],
    scaling=['ruspini', 'ruspini', 100.0],
    q_init=100.0,
    neighbourhood=1)"

# The paper's agent (sb3_friq.paper.paper_agent_kwargs): its cart-pole with Martin's start and three s1 states,
# the 2268-rule base, alpha 0.3, gamma 1, no exploration. About 600 episodes.
sb3_friq/CartPolePaper-v0:
  n_timesteps: !!float 1.5e5
  policy: 'FiveRuleBase'
  env_kwargs:
    initial_state: martin
    quantize: three_s1
  learning_rate: 0.3
  gamma: 1.0
  exploration_initial_eps: 0.0
  exploration_final_eps: 0.0
  policy_kwargs: "paper_policy_kwargs()"
