"""Environments shipped with sb3_friq; registered with Gymnasium on ``import sb3_friq``."""

import gymnasium as gym

from sb3_friq.envs.cartpole_paper import CartPolePaperEnv, quantize
from sb3_friq.envs.cartpole_paper_vec import CartPolePaperVecEnv, quantize_batch
from sb3_friq.envs.frirl import FrirlAcrobotEnv, FrirlMountainCarEnv

PAPER_CARTPOLE_ID = "sb3_friq/CartPolePaper-v0"
FRIRL_MOUNTAIN_CAR_ID = "sb3_friq/FRIRLMountainCar-v0"
FRIRL_ACROBOT_ID = "sb3_friq/FRIRLAcrobot-v0"


def register_envs() -> None:
    """Register ``sb3_friq/CartPolePaper-v0``, ``sb3_friq/FRIRLMountainCar-v0`` and ``sb3_friq/FRIRLAcrobot-v0``
    (idempotent)."""
    if PAPER_CARTPOLE_ID not in gym.registry:
        # The env truncates at its 1000-step success limit itself (and says so in info["is_success"]).
        gym.register(id=PAPER_CARTPOLE_ID, entry_point="sb3_friq.envs.cartpole_paper:CartPolePaperEnv")
    # The FRIRL tasks end at their own 1000-step limit too.
    if FRIRL_MOUNTAIN_CAR_ID not in gym.registry:
        gym.register(id=FRIRL_MOUNTAIN_CAR_ID, entry_point="sb3_friq.envs.frirl:FrirlMountainCarEnv")
    if FRIRL_ACROBOT_ID not in gym.registry:
        gym.register(id=FRIRL_ACROBOT_ID, entry_point="sb3_friq.envs.frirl:FrirlAcrobotEnv")


__all__ = [
    "FRIRL_ACROBOT_ID",
    "FRIRL_MOUNTAIN_CAR_ID",
    "PAPER_CARTPOLE_ID",
    "CartPolePaperEnv",
    "CartPolePaperVecEnv",
    "FrirlAcrobotEnv",
    "FrirlMountainCarEnv",
    "quantize",
    "quantize_batch",
    "register_envs",
]
