"""consequent_bounds: every consequent clipped into [low, high] after each train() call."""

import numpy as np
import pytest

from sb3_friq import FRIQ

#: CartPole-v1 pays 1 per step: with gamma 0.9 and q_init 0 the consequents climb towards 10.
SETTINGS = dict(gamma=0.9, learning_starts=0, policy_kwargs=dict(state_cores=3, q_init=0.0), seed=0)


def learnt(steps: int = 1500, backend: str | None = None, **kwargs) -> FRIQ:
    model = FRIQ("FiveRuleBase", "CartPole-v1", **{**SETTINGS, **kwargs})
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


@pytest.mark.parametrize("bounds", [(1.0, 1.0), (2.0, 1.0), (0.0,), (0.0, float("inf")), (0.0, float("nan")), "low-high", 3.0])
def test_bad_bounds_are_refused(bounds):
    with pytest.raises(ValueError, match="consequent_bounds"):
        FRIQ("FiveRuleBase", "CartPole-v1", consequent_bounds=bounds)
