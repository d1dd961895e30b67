# DDPG + HER with the hyper-parameters of Baselines HER (SPEC section 3)
defaults:
  - algo_schema
  - _self_

name: ddpg
hidden: 256  # 3 x 256 actor and critic
layers: 3
lr_actor: 1.0e-3
lr_critic: 1.0e-3
polyak: 0.95  # once per cycle
gamma: null  # 1 - 1/T
action_l2: 1.0
clip_return: true  # TD target in [-1/(1-gamma), 0]
buffer_size: 1000000  # transitions
batch_size: 256
n_batches: 40  # updates per cycle
her:
  enabled: true
  replay_k: 4  # relabel probability 0.8
exploration:
  random_eps: 0.3
  noise_eps: 0.2
normalizer:
  eps: 0.01
  clip: 5.0
  clip_obs: 200.0
