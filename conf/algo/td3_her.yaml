# TD3 + HER: Fujimoto et al.'s TD3 on the Baselines HER schedule and settings of ddpg_her (SPEC section 8)
defaults:
  - /schema/algo/td3@_here_  # the typed schema: TD3Config in src/vds_torchrl/config.py
  - _self_

name: td3  # algorithm registry entry (src/vds_torchrl/algorithms/__init__.py)
hidden: 256  # units per hidden layer: 3 x 256 actor and each of the twin critics
layers: 3  # hidden layers of the actor and of each critic
lr_actor: 1.0e-3  # Adam learning rate of the actor
lr_critic: 1.0e-3  # Adam learning rate of the twin critics
polyak: 0.95  # target = polyak * target + (1 - polyak) * online, once per cycle; 0 < polyak < 1
gamma: null  # discount; null: 1 - 1/T
action_l2: 1.0  # weight of mean((pi/max_u)^2) in the actor loss (Baselines; Fujimoto: 0)
clip_return: true  # TD target in [-1/(1-gamma), 0]
buffer_size: 1000000  # replay capacity in transitions
replay_memory_budget_gb: 8.0  # above this the buffer is memory-mapped in the run folder
batch_size: 256  # minibatch of one update (<= buffer_size)
n_batches: 40  # updates (critic steps) per cycle
policy_noise: 0.2  # target smoothing noise std, fraction of max_u (Fujimoto: 0.2)
noise_clip: 0.5  # clip of the smoothing noise, fraction of max_u (Fujimoto: 0.5)
policy_delay: 2  # actor step every policy_delay updates (Fujimoto: 2); targets: once per cycle
her:  # hindsight experience replay ("future" strategy)
  enabled: true  # false: plain TD3 (algo=td3)
  replay_k: 4  # relabel probability 1 - 1/(1 + replay_k) = 0.8; >= 0
exploration:  # behaviour policy of the training rollouts (Baselines', not Fujimoto's N(0, 0.1))
  random_eps: 0.3  # probability of a uniformly random action, in [0, 1]
  noise_eps: 0.2  # gaussian noise std as a fraction of max_u, in [0, 1]
normalizer:  # running mean/std of observations and goals
  eps: 0.01  # lower bound of the std
  clip: 5.0  # clip of the normalised value
  clip_obs: 200.0  # clip of raw observations and goals
  source: her_samples  # stats from: her_samples (Baselines: HER samples of new episodes) | visited (mrl)
