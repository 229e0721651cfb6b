"""Ablation grids (the paper's Table 3): a base spec and axes, expanded into run specs, trained
on local worker processes or a Ray cluster, resumable, tabulated with bar plots.

* :mod:`semx.ablation.grid`: the grid file and its pure expansion into cells and trials;
* :mod:`semx.ablation.trial`: one trial (train, evaluate, summarize), the same under every executor;
* :mod:`semx.ablation.local` / :mod:`semx.ablation.ray_executor`: the executors;
* :mod:`semx.ablation.store`: the output folder, one run folder per trial keyed by spec hash;
* :mod:`semx.ablation.table`: Table 3 and Fig. 5;
* :mod:`semx.ablation.runner`: :func:`run_ablation`, what ``semx ablate`` calls.
"""

from semx.ablation.grid import Cell, Grid, Trial, expand, grid_from_mapping, load_grid
from semx.ablation.runner import AblationResult, GridProgress, run_ablation

__all__ = ["AblationResult", "Cell", "Grid", "GridProgress", "Trial", "expand", "grid_from_mapping",
           "load_grid", "run_ablation"]
