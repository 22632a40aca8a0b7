"""Environments shipped with sb3_friq; registered with Gymnasium on ``import sb3_friq``."""

import gymnasium as gym

from sb3_friq.envs.cartpole_paper import CartPolePaperEnv, quantize
from sb3_friq.envs.cartpole_paper_vec import CartPolePaperVecEnv, quantize_batch

PAPER_CARTPOLE_ID = "sb3_friq/CartPolePaper-v0"


def register_envs() -> None:
    """Register ``sb3_friq/CartPolePaper-v0`` (idempotent)."""
    if PAPER_CARTPOLE_ID not in gym.registry:
        # The env truncates at its 1000-step success limit itself (and says so in info["is_success"]).
        gym.register(id=PAPER_CARTPOLE_ID, entry_point="sb3_friq.envs.cartpole_paper:CartPolePaperEnv")


__all__ = ["PAPER_CARTPOLE_ID", "CartPolePaperEnv", "CartPolePaperVecEnv", "quantize", "quantize_batch", "register_envs"]
