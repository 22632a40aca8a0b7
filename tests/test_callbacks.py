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
    callback = attach(model, RuleBaseSliceCallback(dims=(2, 3), resolution=9, pixels=1, annotate=False))
    # Push right (action 1) where the pole leans right (theta > 0), left where it leans left: the greedy panel
    # splits at theta = 0 along the first (horizontal) slice dimension.
    set_q(model, lambda p: lean_q(p, push=1) + p[:, 3] / 10)
    image = callback.render()
    assert image is callback.panels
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
    assert (logged[-1].height, logged[-1].width) == callback.image.shape[:2] == (368, 800)  # the annotated figure


def test_the_figure_explains_itself() -> None:
    model = make_model()
    callback = attach(model, RuleBaseSliceCallback(dims=(2, 3), resolution=9, names=("pole angle", "angular velocity")))
    set_q(model, lambda p: lean_q(p, push=1) + p[:, 3] / 10)
    image = callback.render()
    assert image.dtype == np.float32 and image.shape[2] == 3 and image.shape[1] > 600
    figure = callback.figure()
    greedy, max_q, colour_bar = figure.axes
    for axes in (greedy, max_q):
        # Both axes named, and scaled over the slice's ranges (the outermost cores by default).
        assert axes.get_xlabel() == "pole angle (dimension 2)" and axes.get_ylabel() == "angular velocity (dimension 3)"
        assert axes.get_xlim() == pytest.approx((-0.2, 0.2)) and axes.get_ylim() == pytest.approx((-2.0, 2.0))
    (legend,) = figure.legends
    assert [text.get_text() for text in legend.get_texts()] == ["action 0", "action 1"]
    assert "2 of the 2 action cores" in legend.get_title().get_text()
    assert colour_bar.get_ylabel() == "max Q" and colour_bar.get_ylim() == pytest.approx((0.3, 1.2))
    assert "step 0" in figure._suptitle.get_text() and "dimension 0 = 0, dimension 1 = 0" in figure._suptitle.get_text()


def test_the_legend_uses_labels_and_distinct_colours() -> None:
    from sb3_friq.callbacks import action_colours

    labels = [["L", "M", "R"]] * 3 + [[f"A{u}" for u in range(21)]]
    kwargs = dict(state_cores=3, action_cores=np.linspace(-2, 2, 21), labels=labels)
    model = FRIQ("FiveRuleBase", "Pendulum-v1", policy_kwargs=kwargs)
    callback = attach(model, RuleBaseSliceCallback(dims=(0, 2), resolution=5))
    callback.render()
    (legend,) = callback.figure().legends
    assert [text.get_text() for text in legend.get_texts()] == labels[-1]
    colours = action_colours(21)
    assert len({tuple(np.round(c, 3)) for c in colours}) == 21 and np.allclose(action_colours(2), ACTION_COLOURS[:2])


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(dims=(1, 1)),
        dict(dims=(0,)),
        dict(dims=(0, 1), resolution=1),
        dict(dims=(0, 1), log_freq=0),
        dict(dims=(0, 1), pixels=0),
        dict(dims=(0, 1), ranges=((1, 0), (0, 1))),
        dict(dims=(0, 1), names=("x",)),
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


def test_without_matplotlib_the_bare_panels_are_logged_with_a_warning(monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib.util

    find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "matplotlib" else find_spec(name, *a))
    with pytest.warns(UserWarning, match="matplotlib is not installed"):
        callback = RuleBaseSliceCallback(dims=(2, 3), resolution=4, pixels=2)
    attach(make_model(), callback)
    assert callback.render() is callback.panels and callback.panels.shape == (8, 18, 3)
