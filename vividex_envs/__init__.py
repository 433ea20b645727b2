"""vividex-envs: ViViDex dexterous manipulation tasks as Gymnasium environments.

Importing the package registers the environments::

    import gymnasium as gym
    env = gym.make("vividex_envs:ViViDex-Relocate-v0")
"""

from __future__ import annotations

import gymnasium as gym

from vividex_envs._vividex import UnknownNameError, VividexDataError, __version__, build_profile

__all__ = ["UnknownNameError", "VividexDataError", "__version__", "build_profile", "ENV_IDS"]

ENV_IDS = ("ViViDex-Relocate-v0", "ViViDex-Pour-v0", "ViViDex-PlaceInside-v0")


def _register() -> None:
    if "ViViDex-Relocate-v0" not in gym.registry:
        gym.register(
            id="ViViDex-Relocate-v0",
            entry_point="vividex_envs.envs.relocate:RelocateEnv",
            vector_entry_point="vividex_envs.vector:RelocateVectorEnv",
        )
    for env_id, module, name in (("ViViDex-Pour-v0", "pour", "Pour"),
                                 ("ViViDex-PlaceInside-v0", "place_inside", "PlaceInside")):
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point=f"vividex_envs.envs.{module}:{name}Env",
                vector_entry_point=f"vividex_envs.envs.{module}:{name}VectorEnv",
            )


_register()
