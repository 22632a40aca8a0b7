"""consequent_bounds: every consequent clipped into [low, high] after each train() call."""

import numpy as np
import pytest
import torch as th

from sb3_friq import FRIQ

#: CartPole-v1 pays 1 per step: with gamma 0.9 and q_init 0 the consequents climb towards 10. The update (11) without
#: the default alpha's traces (the traced update is clipped the same way, last test).
SETTINGS = dict(gamma=0.9, learning_starts=0, trace_decay=0.0, policy_kwargs=dict(state_cores=3, q_init=0.0), seed=0)


class CheckedFRIQ(FRIQ):
    """Records the largest consequent (and target consequent) after each train() call."""

    def train(self, gradient_steps: int, batch_size: int) -> None:
        super().train(gradient_steps, batch_size)
        largest = [float(np.asarray(self.policy.q_array).max())]
        if self._target_q is not None:
            largest.append(float(np.asarray(self._target_q).max()))
        self.largest = [*getattr(self, "largest", []), max(largest)]


def learnt(steps: int = 1500, backend: str | None = None, **kwargs) -> FRIQ:
    model = CheckedFRIQ("FiveRuleBase", "CartPole-v1", **{**SETTINGS, **kwargs})
    if backend is not None:
        model.policy.use_backend(backend)  # "torch": the consequents are clipped as a tensor, not a NumPy view
    model.learn(steps)
    return model


@pytest.mark.parametrize("replay, backend", [(False, None), (True, None), (False, "torch"), (True, "torch")])
def test_the_consequents_stay_within_the_bounds_where_they_would_leave_them(replay, backend):
    free = learnt(replay=replay, backend=backend).policy.rule_q.numpy()
    bounded = learnt(replay=replay, backend=backend, consequent_bounds=(0.0, 3.0)).policy.rule_q.numpy()
    assert free.max() > 3.0  # without the bounds the consequents leave [0, 3] ...
    assert bounded.min() >= 0.0 and bounded.max() <= 3.0  # ... with them they do not
    assert np.isclose(bounded.max(), 3.0)


@pytest.mark.parametrize("replay", [False, True])
def test_every_train_call_leaves_the_consequents_within_the_bounds(replay):
    free = learnt(replay=replay)
    bounded = learnt(replay=replay, consequent_bounds=(0.0, 3.0))
    assert max(free.largest) > 3.0 and max(bounded.largest) <= 3.0
    # Within the bounds from early on (not only once learn() returns): most calls end at the upper bound.
    assert np.mean(np.isclose(bounded.largest, 3.0)) > 0.5


def test_rules_set_outside_the_bounds_are_clipped_at_the_next_train_call_and_so_is_the_target_copy():
    model = CheckedFRIQ(
        "FiveRuleBase", "CartPole-v1", replay=True, target_update_interval=10_000, consequent_bounds=(0.0, 3.0), **SETTINGS
    )
    policy = model.policy
    policy.set_rules(policy.rule_points, th.full_like(policy.rule_q, 5.0))  # by hand, outside the bounds
    model.learn(100)
    # The target copy was taken from the rules as set (5) before the first clip; it is clipped with them.
    assert max(model.largest) <= 3.0 and float(np.asarray(model._target_q).max()) <= 3.0


def test_bounds_that_never_bind_change_nothing():
    free = learnt().policy.rule_q.numpy()
    wide = learnt(consequent_bounds=(-1e6, 1e6)).policy.rule_q.numpy()
    assert np.array_equal(free, wide)


def test_the_bounds_survive_save_and_load(tmp_path):
    model = learnt(steps=200, consequent_bounds=[0.0, 3.0])
    model.save(tmp_path / "model")
    loaded = FRIQ.load(tmp_path / "model", env=model.get_env())
    assert loaded.consequent_bounds == (0.0, 3.0)
    loaded.learn(1500)
    assert loaded.policy.rule_q.numpy().max() <= 3.0


def test_bounds_given_to_load_are_checked_against_the_saved_q_init_and_bind_at_the_next_train_call(tmp_path):
    model = learnt(steps=300)  # q_init 0, the consequents climb above 1 within these steps
    assert model.policy.rule_q.numpy().max() > 1.0
    model.save(tmp_path / "model")
    with pytest.raises(
        ValueError, match=r"do not build a rule base: q_init=0 lies outside consequent_bounds=\(0.5, 1.0\): choose"
    ):
        FRIQ.load(tmp_path / "model", env=model.get_env(), consequent_bounds=(0.5, 1.0))
    loaded = FRIQ.load(tmp_path / "model", env=model.get_env(), consequent_bounds=(-1.0, 1.0))
    assert np.array_equal(loaded.policy.rule_q.numpy(), model.policy.rule_q.numpy())  # loading itself clips nothing
    loaded.learn(10)
    assert loaded.policy.rule_q.numpy().max() <= 1.0


def test_a_q_init_outside_the_bounds_is_refused_and_arrays_are_taken():
    with pytest.raises(ValueError, match="q_init=5 lies outside consequent_bounds"):
        FRIQ("FiveRuleBase", "CartPole-v1", policy_kwargs=dict(q_init=5.0), consequent_bounds=(0.0, 3.0))
    model = FRIQ("FiveRuleBase", "CartPole-v1", policy_kwargs=dict(q_init=1.0), consequent_bounds=np.array([0, 3]))
    assert model.consequent_bounds == (0.0, 3.0)


@pytest.mark.parametrize("bounds", [(1.0, 1.0), (2.0, 1.0), (0.0,), (0.0, float("inf")), (0.0, float("nan")), "low-high", 3.0])
def test_bad_bounds_are_refused(bounds):
    with pytest.raises(ValueError, match="consequent_bounds"):
        FRIQ("FiveRuleBase", "CartPole-v1", consequent_bounds=bounds)


def test_the_traced_update_is_clipped_too():
    free = learnt(trace_decay=0.9, trace_kind="replacing").policy.rule_q.numpy()
    bounded = learnt(trace_decay=0.9, trace_kind="replacing", consequent_bounds=(0.0, 3.0)).policy.rule_q.numpy()
    assert free.max() > 3.0
    assert bounded.min() >= 0.0 and bounded.max() <= 3.0 and bounded.max() > 2.9
