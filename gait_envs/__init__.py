"""gait_envs: planar bipeds of Celik's dissertation as Gymnasium environments.

Importing the package registers the environments with Gymnasium.
"""
from gymnasium.envs.registration import register

__version__ = "0.1.0"

# max_episode_steps = the default time_limit / control_dt: 15 s / 25 ms, 5 s / 10 ms, 10 s / 10 ms
register(id="Sprint20m-v0", entry_point="gait_envs.envs.sprint:SprintEnv", max_episode_steps=600)
register(id="MaxSpeed-v0", entry_point="gait_envs.envs.musculo:MaxSpeedEnv", max_episode_steps=500)
register(id="Walk-v0", entry_point="gait_envs.envs.musculo:WalkEnv", max_episode_steps=1000)
