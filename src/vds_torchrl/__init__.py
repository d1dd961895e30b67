"""vds_torchrl: DDPG + HER with Value Disagreement Sampling, on TorchRL.

Importing the package registers the maze ids ``vds_torchrl/Maze{A,B,C}-v0`` with gymnasium,
as ``import gymnasium_robotics`` does for its own envs.
"""

from vds_torchrl.envs.registry import register_gym_ids

__version__ = "0.1.0"

register_gym_ids()
