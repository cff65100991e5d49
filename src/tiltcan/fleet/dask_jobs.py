"""The same per-log job on a Dask cluster (``--dask ADDRESS`` or ``--dask local``).

Workers need tiltcan (with the ``fleet`` extra) installed and must see the input
and output paths: a shared filesystem, or fsspec URLs (``s3://``, ``gs://``, ...)
with the filesystem package installed on every worker. See docs/fleet.md.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from tiltcan.errors import TiltcanError

if TYPE_CHECKING:
    from distributed import Client, LocalCluster

    from tiltcan.config import Settings
    from tiltcan.fleet.jobs import LogResult


class ClusterError(TiltcanError):
    """The Dask scheduler cannot be reached or the extra is not installed."""


def _client(address: str, workers: int) -> "tuple[Client, LocalCluster | None]":
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:
        raise ClusterError("--dask needs the fleet extra: pip install 'tiltcan[fleet]'") from exc
    if address == "local":
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        return Client(cluster), cluster
    try:
        return Client(address, timeout="10s"), None
    except (OSError, TimeoutError) as exc:
        raise ClusterError(f"--dask {address}: cannot reach the scheduler: {exc}") from exc


def run_dask(jobs: list[tuple[str, str]], settings: "Settings", engine: str, address: str, workers: int,
             on_done: "Callable[[LogResult], None] | None" = None) -> "list[LogResult]":
    """Every (input, output) job as one Dask task of :func:`process_one`; results in order."""
    client, cluster = _client(address, workers)
    try:
        return run_dask_on(client, jobs, settings, engine, on_done)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()



def run_dask_on(client: "Client", jobs: list[tuple[str, str]], settings: "Settings", engine: str,
                on_done: "Callable[[LogResult], None] | None" = None) -> "list[LogResult]":
    """The jobs on an open ``distributed.Client``, one task of :func:`process_one` per log."""
    from distributed import as_completed

    from tiltcan.fleet.jobs import process_one

    futures = [client.submit(process_one, src, dst, settings, engine, pure=False) for src, dst in jobs]
    where = {f.key: i for i, f in enumerate(futures)}
    results: dict[int, LogResult] = {}
    for fut in as_completed(futures):
        res = fut.result()
        results[where[fut.key]] = res
        if on_done is not None:
            on_done(res)
    return [results[i] for i in range(len(jobs))]
