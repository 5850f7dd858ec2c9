"""Executors: the same study gives the same record whether its cases run here, in local
processes or on Dask. Reference: the serial run (``small_reference``); every value but
the wall times must be identical, since each case is the same deterministic design."""

from __future__ import annotations

import logging

from fourdp.study import load_study, open_study, run_study

from .conftest import make_dir, same_results


def test_dask_local_cluster_gives_the_serial_results(small_reference, tmp_path, plugins):
    from distributed import LocalCluster
    spec = load_study(make_dir(tmp_path), plugins)
    out = tmp_path / "runs" / "small.h5"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                      dashboard_address=None, silence_logs=logging.ERROR) as cluster:
        result = run_study(spec, output=out, scheduler=cluster.scheduler_address)
    assert result.executor == f"dask ({cluster.scheduler_address})"
    assert result.exit_code == 0 and result.simulated == int(open_study(out).iterations.sum())
    assert same_results(open_study(out), open_study(small_reference)) == []
