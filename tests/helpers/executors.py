"""Helpers shared by the unit, engine and slow tests of executors."""

from __future__ import annotations

import pytest


def _dask_cluster():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                       dashboard_address=None)
    return cluster, distributed.Client(cluster)
