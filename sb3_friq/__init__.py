"""sb3_friq: FRIQ-learning (fuzzy rule interpolation-based Q-learning) for Stable-Baselines3."""

from sb3_friq.friq import FRIQ
from sb3_friq.policies import FiveRuleBase

__version__ = "0.1.0"

__all__ = ["FRIQ", "FiveRuleBase", "__version__"]
