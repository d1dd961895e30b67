# DDPG + HER with mrl's FetchPush benchmark settings (SPEC section 8): spitis/mrl
# experiments/benchmarks/train_her.py with best_slide_config (mrl/configs/continuous_off_policy.py).
# Run it with 8 envs: `vds-train algo=ddpg_her_mrl env=fetch_push env.num_envs=8` (env.num_envs is
# in the env group, which an algo yaml cannot set cleanly; without the override a run has 2 envs).
# Differences from mrl, as faithfully as our components allow:
# - updates: mrl optimises once every 2 env steps counted per env (4 optimisations per step of its
#   8 envs), interleaved with the steps; we do the same number, 200 per cycle of 8 x 50 = 400
#   transitions, all after the cycle's collection (n_batches below; 25 would be one per 2 steps
#   of the vectorised env, 1/8 of mrl's)
# - epochs: mrl evaluates every 5,000 env steps; ours are env.n_cycles cycles (fetch_push: 50 x 400
#   = 20,000 transitions; set trainer.n_cycles to change it)
# - HER: mrl draws the future/actual/original split by a multinomial per batch, ours by a uniform
#   draw per transition (same law); mrl uses only future goals for its first 25,000 env steps
#   (future_warm_up, counted in env steps taken; ours counts stored transitions, so the switch comes
#   up to one cycle later: 25,200 stored against mrl's step 25,008); actual goals
#   are the desired goal of a uniform stored episode (mrl: of a uniform stored transition, the same law for
#   equal-length episodes; both may pick the transition's own episode); with a curriculum ours is the
#   curriculum's goal (the one stored), mrl's the env's own desired goal, kept beside the pursued one
#   (the same with curriculum=uniform); future offsets are uniform
#   over t+1..T (mrl rounds u * steps_left, which halves the weight of the two ends)
# - normaliser: as mrl's, from every visited (observation, desired goal) state of the new episodes
#   (normalizer.source=visited), but once per cycle, not per step; std floor max(std, 1e-4) against
#   mrl's sqrt(var + 1e-8) (the same floor for constant features, e.g. FetchPush's object z)
# - one backward of critic + actor loss, the actor's through the critic before its step; mrl steps
#   the critic first and computes the actor loss on the updated critic
# - evaluation: 10 episodes per env (80 with 8 envs) per epoch; mrl 24
# - the critic sees u / max_u (Fetch: max_u = 1, no difference)
# - warm-up and random actions are counted in whole cycles (mrl: in whole episodes, as its buffer
#   grows when episodes end; with 8 envs of T = 50 the two agree: 12 cycles without updates, 25 random)
# - the VDS ensemble (curriculum=vds) keeps plain members without LayerNorm (mrl has no VDS)
defaults:
  - ddpg_her  # everything else as DDPG + HER (Baselines)
  - _self_

name: ddpg  # the DDPG agent (algorithm registry)
hidden: 512  # mrl: actor and critic 3 x 512
layers: 3  # hidden layers
layer_norm: true  # LayerNorm after each hidden linear layer, before the activation (mrl's FCBody with nn.LayerNorm)
activation: gelu  # mrl's FCBody default: train_her.py builds its nets without an activ argument (not best_slide_config's relu)
init: orthogonal  # mrl's layer_init: orthogonal weights, zero biases, actor and critic output layers x 0.1
lr_actor: 1.0e-3  # mrl: Adam 1e-3
lr_critic: 1.0e-3  # mrl: Adam 1e-3
polyak: 0.95  # mrl's target_network_update_frac 0.05: target = 0.95 * target + 0.05 * online
target_update_every: 10  # mrl's target_network_update_freq: one target update every 10 optimisations
gamma: 0.98  # mrl: 0.98
action_l2: 0.01  # mrl's action_l2_regularization 1e-2
clip_return: true  # TD targets in [-1/(1-gamma), 0] = [-50, 0], mrl's clip_target_range
buffer_size: 2500000  # mrl's replay_size 2.5e6 transitions
batch_size: 2000  # mrl: 2000
n_batches: 200  # updates per cycle: one per 2 env steps counted per env (8 x 50 / 2), see above
warmup_steps: 5000  # mrl's warm_up: no optimisation before 5,000 env steps
random_steps: 10000  # mrl's initial_explore: uniformly random actions for the first 10,000 env steps
her:  # mrl's futureactual_2_2: 2/5 future, 2/5 actual (other episodes' goals), 1/5 original
  enabled: true  # relabelling on
  replay_k: 2  # future share 2 / (1 + 2 + 2) = 0.4
  actual_k: 2  # actual share 2 / (1 + 2 + 2) = 0.4
  future_warm_up: 25000  # mrl's future_warm_up: only future goals until 25,000 transitions are stored
normalizer:  # mrl's normaliser (mrl/modules/normalizer.py)
  eps: 1.0e-4  # std floor: mrl's sqrt(var + 1e-8); Baselines' 0.01 flattens FetchPush's object z and tilt
  source: visited  # mrl updates it from the visited [obs, desired goal] states, not from HER samples
exploration:  # mrl's behaviour policy
  random_eps: 0.2  # mrl's eexplore: 20% uniformly random actions
  noise_eps: 0.1  # mrl's action_noise: Gaussian std 0.1 of max_u
