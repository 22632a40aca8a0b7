"""``learning_rate_fraction``: the learning-rate schedule runs over the first fraction of ``learn()`` and keeps its last
value afterwards, so that an rl_zoo3 file's ``lin_<alpha>`` can stand for ``LinearSchedule(alpha, 0.0, f)``."""

import numpy as np
import pytest
from stable_baselines3.common.utils import LinearSchedule

from sb3_friq import FRIQ
from tests.test_averaging import consequents, grid_model
from tests.test_safe_load import rewrite

STEPS = 400


class AlphaRecordingFRIQ(FRIQ):
    """FRIQ that records, at every ``train()`` call, learn()'s progress remaining, the alpha used and the consequents."""

    def train(self, gradient_steps: int, batch_size: int) -> None:
        remaining = self._current_progress_remaining
        super().train(gradient_steps, batch_size)
        if not hasattr(self, "records"):
            self.records = []
        alpha = self.logger.name_to_value["train/learning_rate"]
        self.records.append((remaining, alpha, consequents(self)))


def test_the_schedule_runs_over_the_fraction_then_holds_its_last_value():
    model = grid_model(AlphaRecordingFRIQ, learning_rate=LinearSchedule(0.5, 0.0, 1.0), learning_rate_fraction=0.75)
    model.learn(STEPS)
    compressed = LinearSchedule(0.5, 0.0, 0.75)
    for remaining, alpha, _ in model.records:
        assert alpha == pytest.approx(compressed(remaining), abs=1e-12)
    frozen = [q for remaining, alpha, q in model.records if 1.0 - remaining >= 0.75]
    learning = [alpha for remaining, alpha, _ in model.records if 1.0 - remaining < 0.7]
    assert len(frozen) > 50 and min(learning) > 0.0
    # From three quarters of learn() on, alpha is 0: the rule base no longer changes.
    for q in frozen[1:]:
        np.testing.assert_array_equal(q, frozen[0])
    # ... and it learns as the compressed schedule itself does.
    direct = grid_model(learning_rate=compressed)
    direct.learn(STEPS)
    np.testing.assert_allclose(consequents(model), consequents(direct), rtol=1e-9, atol=1e-9)
    assert not np.allclose(
        consequents(model), consequents(grid_model(learning_rate=LinearSchedule(0.5, 0.0, 1.0)).learn(STEPS))
    )


def test_a_constant_rate_is_unchanged_and_the_default_is_the_whole_of_learn():
    model = grid_model(learning_rate=0.3, learning_rate_fraction=0.5).learn(STEPS)
    plain = grid_model(learning_rate=0.3).learn(STEPS)  # built after the first one learnt: seeding is global
    assert plain.learning_rate_fraction == 1.0
    np.testing.assert_array_equal(consequents(model), consequents(plain))


@pytest.mark.parametrize("value", [0.0, -0.5, 1.5, float("nan"), True, "0.75", None])
def test_bad_fractions_are_refused(value):
    with pytest.raises(ValueError, match="learning_rate_fraction must be a fraction of learn"):
        grid_model(learning_rate_fraction=value)


def test_the_fraction_is_saved_and_older_files_load_with_the_whole_of_learn(tmp_path):
    model = grid_model(learning_rate=LinearSchedule(0.5, 0.0, 1.0), learning_rate_fraction=0.75)
    model.learn(50)
    model.save(tmp_path / "model.zip")
    assert FRIQ.load(tmp_path / "model.zip").learning_rate_fraction == 0.75
    rewrite(tmp_path / "model.zip", tmp_path / "old.zip", dropped=["learning_rate_fraction"])
    assert FRIQ.load(tmp_path / "old.zip").learning_rate_fraction == 1.0
