# SAC + HER: torchrl's SAC with the paper's SAC settings (Appendix D) on the Baselines HER schedule (SPEC section 8)
defaults:
  - /schema/algo/sac@_here_  # the typed schema: SACConfig in src/vds_torchrl/config.py
  - _self_

name: sac  # algorithm registry entry (src/vds_torchrl/algorithms/__init__.py)
hidden: 256  # units per hidden layer: 3 x 256 actor and each of the twin critics
layers: 3  # hidden layers of the actor and of each critic
lr_actor: 1.0e-3  # Adam learning rate of the actor (paper, Appendix D: 1e-3)
lr_critic: 1.0e-3  # Adam learning rate of the twin critics (paper: 1e-3)
polyak: 0.95  # target critics = polyak * target + (1 - polyak) * online, once per cycle; 0 < polyak < 1
gamma: null  # discount; null: 1 - 1/T
action_l2: 0.0  # weight of mean((a/max_u)^2) in the actor loss; 0: torchrl's SAC actor loss
clip_return: true  # TD target (with its entropy term) in [-1/(1-gamma), 0]
buffer_size: 2000000  # replay capacity in transitions (paper: 2e6)
replay_memory_budget_gb: 8.0  # above this the buffer is memory-mapped in the run folder
batch_size: 1000  # minibatch of one update (paper: 1000; <= buffer_size)
n_batches: 40  # updates per cycle (the Baselines schedule of ddpg_her)
alpha_init: 0.1  # initial entropy temperature; torchrl: 1.0, which keeps FetchReach at 0.05 for 3 epochs (docs/results/backbones)
fixed_alpha: false  # false: learn alpha towards target_entropy (torchrl's default)
target_entropy: null  # null: torchrl's auto, -action_dim
lr_alpha: 1.0e-3  # Adam learning rate of log(alpha) (the paper's one learning rate)
her:  # hindsight experience replay ("future" strategy)
  enabled: true  # false: plain SAC (algo=sac)
  replay_k: 4  # relabel probability 1 - 1/(1 + replay_k) = 0.8; >= 0
exploration:  # extra noise on the sampled action of the training rollouts (0, 0: the policy's own samples)
  random_eps: 0.0  # probability of a uniformly random action, in [0, 1]
  noise_eps: 0.0  # gaussian noise std as a fraction of max_u, in [0, 1]
normalizer:  # running mean/std of observations and goals
  eps: 0.01  # lower bound of the std
  clip: 5.0  # clip of the normalised value
  clip_obs: 200.0  # clip of raw observations and goals
  source: her_samples  # stats from: her_samples (Baselines: HER samples of new episodes) | visited (mrl)
