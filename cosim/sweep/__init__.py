"""Robustness sweeps: many runs over the uncertainty region (and plant-parameter spreads), on Dask.

Library use (the CLI ``upfc-cosim sweep`` is a thin shell over this; docs/sweep.md, "Library use")::

    from cosim.sweep import Settings, grid_points, plan_tasks, run_sweep

    if __name__ == "__main__":      # in a script: the local Dask cluster's workers import it again
        points = grid_points(10, 10)                          # the paper's region, 0.7..1.15 x 0.1..0.3 pu
        tasks = plan_tasks(points, ["pi", "published"], ["pe2-step"])
        outcome = run_sweep(tasks, Settings(engine="monolithic", model="linear", step=1e-2), "sweep.parquet")

Modules: :mod:`~cosim.sweep.grid` (points), :mod:`~cosim.sweep.tasks` (one row, on a worker),
:mod:`~cosim.sweep.engines` (point evaluators, cached per worker), :mod:`~cosim.sweep.store` (the resumable
results file), :mod:`~cosim.sweep.runner` (serial / Dask execution), :mod:`~cosim.sweep.maps` (PNG maps and the
worst-case table). Importing this package does not import Dask.
"""
from cosim.sweep.grid import REGION, SPREAD_PARAMETERS, Point, Region, grid_points, sample_points
from cosim.sweep.runner import SweepOutcome, connect, plan_tasks, run_sweep
from cosim.sweep.store import COLUMNS, ResultStore, read_results
from cosim.sweep.tasks import ENGINES, Settings, Task, evaluate

__all__ = ["REGION", "SPREAD_PARAMETERS", "Point", "Region", "grid_points", "sample_points", "SweepOutcome",
           "connect", "plan_tasks", "run_sweep", "COLUMNS", "ResultStore", "read_results", "ENGINES", "Settings",
           "Task", "evaluate"]
