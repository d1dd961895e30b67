"""vds_torchrl: DDPG + HER with Value Disagreement Sampling, on TorchRL."""

__version__ = "0.1.0"
