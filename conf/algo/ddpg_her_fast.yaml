# The strong preset for a 2-core CPU (issue 15): mrl's FetchPush settings (ddpg_her_mrl) at a quarter
# of the update cost, for `trainer.precision=auto` (bf16 on AMX / AVX512-BF16 CPUs). Run it with 8 envs:
# `vds-train algo=ddpg_her_fast env=fetch_push env.num_envs=8 trainer.precision=auto`.
# Everything else is mrl's (GELU, orthogonal init, future-only warm-up) but the normaliser, which
# stays Baselines' (the one its committed 250k runs used): mrl's, tested on the same 2 seeds, also
# made one of two learn. Its normaliser samples (normalizer.source=her_samples) follow the 2:2:1 split
# from the start, also during the future-only warm-up, where the training batches are all future goals
# (Baselines' normaliser follows the training split). How it was chosen and what it reaches: docs/results/backbones/README.md.
defaults:
  - ddpg_her_mrl  # mrl's settings: LayerNorm nets, futureactual HER, warm-up, random steps, polyak
  - _self_

hidden: 256  # 3 x 256 instead of mrl's 3 x 512 (about 1/4 of the FLOPs per sample)
batch_size: 1000  # instead of mrl's 2000
normalizer:  # Baselines' normaliser, as in the preset's committed runs (ddpg_her_mrl has mrl's)
  eps: 0.01  # std floor (mrl: 1e-4)
  source: her_samples  # stats from HER samples of the new episodes (mrl: visited states)
