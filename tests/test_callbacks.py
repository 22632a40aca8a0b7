"""RuleBaseSliceCallback: a TensorBoard image of greedy action and max Q over a 2-D slice of the state space."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch as th
from tensorboard.backend.event_processing.event_accumulator import IMAGES, EventAccumulator

from sb3_friq import FRIQ
from sb3_friq.callbacks import ACTION_COLOURS, RuleBaseSliceCallback

CORES = [[-2.4, 0.0, 2.4], [-2.0, 0.0, 2.0], [-0.2, 0.0, 0.2], [-2.0, 0.0, 2.0]]


def make_model(tmp_path: Path | None = None) -> FRIQ:
    return FRIQ(
        "FiveRuleBase",
        "CartPole-v1",
        seed=0,
        tensorboard_log=None if tmp_path is None else str(tmp_path),
        policy_kwargs=dict(state_cores=CORES, scaling=["ruspini"] * 4 + [100.0]),
    )


def attach(model: FRIQ, callback: RuleBaseSliceCallback) -> RuleBaseSliceCallback:
    callback.init_callback(model)
    return callback


def lean_q(points: th.Tensor, push: int) -> th.Tensor:
    """1 for action ``push`` where the pole leans right, for the other action where it leans left; 0.5 upright."""
    lean = th.sign(points[:, 2])
    wanted = th.where(lean > 0, push, 1 - push)
    return th.where(lean == 0, 0.5, (points[:, 4] == wanted).to(th.float64))


def set_q(model: FRIQ, q_of: callable) -> None:
    """Consequents as a function of the rule points ``[R, 5]`` (state, then action)."""
    points = model.policy.rule_points.clone()
    model.policy.set_rules(points, q_of(points).to(th.float64))


def test_picture_follows_the_rule_base() -> None:
    model = make_model()
    callback = attach(model, RuleBaseSliceCallback(dims=(2, 3), resolution=9, pixels=1))
    # Push right (action 1) where the pole leans right (theta > 0), left where it leans left: the greedy panel
    # splits at theta = 0 along the first (horizontal) slice dimension.
    set_q(model, lambda p: lean_q(p, push=1) + p[:, 3] / 10)
    image = callback.render()
    assert image.shape == (9, 19, 3) and image.dtype == np.float32
    assert (callback.greedy[:, :4] == 0).all() and (callback.greedy[:, 5:] == 1).all(), callback.greedy
    assert np.allclose(image[:, 0], ACTION_COLOURS[0]) and np.allclose(image[:, 8], ACTION_COLOURS[1])
    # max Q grows with theta_dot, the second slice dimension, which runs bottom to top: highest (yellow) at the
    # top left (theta = -0.2, theta_dot = 2: q = 1.2), lowest (dark) at the bottom middle (upright, q = 0.3).
    assert callback.max_q[0, 0] == pytest.approx(1.2) == callback.max_q.max()
    assert callback.max_q[-1, 4] == pytest.approx(0.3) == callback.max_q.min()
    assert np.allclose(image[0, 10], [0.99, 0.91, 0.15]) and np.allclose(image[-1, 14], [0.27, 0.0, 0.33])

    # The opposite rule base gives the opposite picture.
    set_q(model, lambda p: lean_q(p, push=0) - p[:, 3] / 10)
    flipped = callback.render().copy()
    assert (callback.greedy[:, :4] == 1).all() and (callback.greedy[:, 5:] == 0).all(), callback.greedy
    assert not np.allclose(flipped, image)


def test_fixed_values_and_ranges() -> None:
    model = make_model()
    callback = attach(model, RuleBaseSliceCallback(dims=(0, 2), fixed=[9.0, 0.5, 9.0, -1.0], ranges=((-1, 1), (-0.1, 0.1))))
    obs, xs, ys = callback.slice_observations()
    assert obs.shape == (48 * 48, 4)
    assert (obs[:, 1] == 0.5).all() and (obs[:, 3] == -1.0).all()
    assert xs[0] == -1 and xs[-1] == 1 and ys[0] == -0.1 and ys[-1] == 0.1
    assert (obs[:48, 0] == xs).all() and (obs[:48, 2] == ys[0]).all()


def test_logs_an_image_to_tensorboard_every_n_steps(tmp_path: Path) -> None:
    model = make_model(tmp_path)
    callback = RuleBaseSliceCallback(dims=(2, 3), resolution=8, log_freq=100)
    model.learn(250, callback=callback)
    events = list((tmp_path / "FRIQ_1").glob("events.out.tfevents.*"))
    accumulator = EventAccumulator(str(events[0]), size_guidance={IMAGES: 0}).Reload()
    assert "rule_base/slice" in accumulator.Tags()[IMAGES]
    logged = accumulator.Images("rule_base/slice")
    assert [event.step for event in logged] == [100, 200, 250]
    assert (logged[-1].width, logged[-1].height) == (4 * 17, 4 * 8)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(dims=(1, 1)),
        dict(dims=(0,)),
        dict(dims=(0, 1), resolution=1),
        dict(dims=(0, 1), log_freq=0),
        dict(dims=(0, 1), pixels=0),
        dict(dims=(0, 1), ranges=((1, 0), (0, 1))),
    ],
)
def test_bad_arguments(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        RuleBaseSliceCallback(**kwargs)


def test_dimensions_checked_against_the_model() -> None:
    model = make_model()
    with pytest.raises(ValueError, match="out of range"):
        attach(model, RuleBaseSliceCallback(dims=(0, 4)))
    with pytest.raises(ValueError, match="fixed needs 4"):
        attach(model, RuleBaseSliceCallback(dims=(0, 1), fixed=[0.0, 0.0]))
