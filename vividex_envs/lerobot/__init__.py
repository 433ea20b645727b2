"""LeRobot integration: datasets of successful rollouts, point-cloud policies, training, evaluation.

- ``vividex_envs.lerobot.dataset``: ``collect`` (``vividex collect``) writes LeRobot v3.0 datasets.
- ``vividex_envs.lerobot.policies``: the LeRobot policies ``vividex_dp3``, ``vividex_dp3_cpu`` and
  ``vividex_pointnet_bc`` (importing it registers them; the plugin distribution
  ``lerobot_policy_vividex`` makes ``lerobot-train --policy.type=...`` find them).
- ``vividex_envs.lerobot.train``: ``train_visual`` (``vividex train-visual``).
- ``vividex_envs.lerobot.evaluate``: run a LeRobot checkpoint in the env (``vividex evaluate``).

Needs the ``lerobot`` extra (Python >= 3.12, lerobot 0.5-0.6); nothing here is imported by
``vividex_envs`` itself. See docs/lerobot.md.
"""
