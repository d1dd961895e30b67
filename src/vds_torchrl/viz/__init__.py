"""Figures and tables from run folders (local files only: no wandb, no torch needed).

``vds-plot SWEEP_DIR`` (:mod:`vds_torchrl.viz.plot_results`) draws the paper's Figure 3
style learning curves and writes the summary tables of a sweep.
"""
