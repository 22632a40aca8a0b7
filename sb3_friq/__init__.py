"""sb3_friq: FRIQ-learning (fuzzy rule interpolation-based Q-learning) for Stable-Baselines3."""

from sb3_friq.envs import register_envs
from sb3_friq.friq import FRIQ
from sb3_friq.policies import FiveRuleBase, TakagiSugenoRuleBase

register_envs()

# The only place the version is written: pyproject.toml reads it from here (setuptools dynamic metadata).
__version__ = "0.1.0"

__all__ = ["FRIQ", "FiveRuleBase", "TakagiSugenoRuleBase", "__version__"]
