#!/usr/bin/env bash
# The curriculum comparison of docs/results/curricula: MazeA and MazeB, 8 curricula, 50 epochs (50k env steps).
# Re-running the same command resumes every run from its checkpoint (resume=auto); add seeds with SEEDS=0,1,2.
set -euo pipefail
cd "$(dirname "$0")/../../.."
SEEDS=${SEEDS:-0}
exec .venv/bin/vds-train -m experiment=paper_baselines \
  env=maze_a,maze_b \
  curriculum=uniform,vds_light,alp_gmm,covar_gmm,riac,goal_gan,mega,omega \
  seed=$SEEDS trainer.n_epochs=50 trainer.progress_bar=false resume=auto viz.every=16 \
  hydra/launcher=parallel hydra.launcher.n_jobs=${JOBS:-2} \
  hydra.sweep.dir=docs/results/curricula/runs
