"""Figures and tables from run folders (local files only: no wandb, no torch needed).

``vds-plot SWEEP_DIR`` (:mod:`vds_torchrl.viz.plot_results`) draws the paper's Figure 3
style learning curves and writes the summary tables of a sweep; the runs are loaded and
aggregated over seeds by :mod:`vds_torchrl.viz.results`.

The goal-space figures (Figure 4) need torch: :mod:`vds_torchrl.viz.goal_maps` computes
their arrays, :mod:`vds_torchrl.viz.heatmaps` draws them (and is ``vds-heatmaps``), and
:mod:`vds_torchrl.viz.callbacks` renders them during training.
"""
