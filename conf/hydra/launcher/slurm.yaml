# SLURM cluster preset over hydra-submitit-launcher (`hydra/launcher=submitit_slurm`): one array task per run.
#   vds-train -m experiment=paper_fetch hydra/launcher=slurm hydra.launcher.partition=cpu
#   vds-train -m experiment=paper_hand hydra/launcher=slurm hydra.launcher.partition=gpu hydra.launcher.gpus_per_task=1
# Every field of the plugin's schema can be overridden as hydra.launcher.<field>=...; the
# sbatch logs go to <sweep dir>/.submitit/<job id>/.
defaults:
  - submitit_slurm
  - _self_

partition: null  # sbatch --partition; null: the cluster's default partition
account: null  # sbatch --account
qos: null  # sbatch --qos
timeout_min: 720  # sbatch --time in minutes: a run takes ~1.1-2 h (HER) to ~9.5-10.5 h (paper-preset VDS, Fetch/Hand) on one CPU core (docs/reproducing.md)
cpus_per_task: 2  # sbatch --cpus-per-task: the paper's setting is 1 CPU + 2 in-process envs per run
gpus_per_task: null  # sbatch --gpus-per-task; 1 with device=auto puts the networks and the replay buffer on the GPU
gpus_per_node: null  # sbatch --gpus-per-node (alternative to gpus_per_task)
mem_gb: 4  # sbatch --mem in GB: ~0.6 GB of process plus the 1e6-transition buffer (~0.15 GB Fetch, ~0.5 GB Hand)
nodes: 1
tasks_per_node: 1
array_parallelism: 64  # at most this many runs of the sweep at once
max_num_timeout: 0  # resubmissions after a timeout; with resume=auto a resubmitted run continues from its checkpoint.pt
setup:  # lines of the sbatch script before srun (e.g. `source /path/to/.venv/bin/activate`)
  - export OMP_NUM_THREADS=$SLURM_CPUS_PER_TASK
