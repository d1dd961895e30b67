# DDPG + HER with the hyper-parameters of Baselines HER (SPEC section 3)
defaults:
  - /schema/algo/ddpg@_here_  # the typed schema: AlgoConfig in src/vds_torchrl/config.py
  - _self_

name: ddpg  # algorithm registry entry (src/vds_torchrl/algorithms/__init__.py)
hidden: 256  # units per hidden layer: 3 x 256 actor and critic
layers: 3  # hidden layers of the actor and of the critic
lr_actor: 1.0e-3  # Adam learning rate of the actor
lr_critic: 1.0e-3  # Adam learning rate of the critic
polyak: 0.95  # target = polyak * target + (1 - polyak) * online, once per cycle; 0 < polyak < 1
gamma: null  # discount; null: 1 - 1/T
action_l2: 1.0  # weight of mean((pi/max_u)^2) in the actor loss
clip_return: true  # TD target in [-1/(1-gamma), 0]
buffer_size: 1000000  # replay capacity in transitions
replay_memory_budget_gb: 8.0  # above this the buffer is memory-mapped in the run folder
batch_size: 256  # minibatch of one DDPG update (<= buffer_size)
n_batches: 40  # updates per cycle
batch_draw: per_cycle  # per_cycle: the cycle's batches in one replay draw | per_update: one each (the draw order of versions before 2026-12-25)
her:  # hindsight experience replay ("future" strategy)
  enabled: true  # false: plain DDPG (algo=ddpg)
  replay_k: 4  # relabel probability 1 - 1/(1 + replay_k) = 0.8; >= 0
exploration:  # behaviour policy of the training rollouts
  random_eps: 0.3  # probability of a uniformly random action, in [0, 1]
  noise_eps: 0.2  # gaussian noise std as a fraction of max_u, in [0, 1]
normalizer:  # running mean/std of observations and goals
  eps: 0.01  # lower bound of the std
  clip: 5.0  # clip of the normalised value
  clip_obs: 200.0  # clip of raw observations and goals
  source: her_samples  # stats from: her_samples (Baselines: HER samples of new episodes) | visited (mrl)
