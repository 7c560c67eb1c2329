"""Where a study's runs execute: a local process pool (the default), a Dask cluster or a Ray cluster.
Each engine runs study.job.run_job on every job and yields (job index, result) as runs complete; the
caller orders them by point. Every worker process keeps one plant FMU across its runs.

Dask and Ray are optional extras, imported only when chosen. Without --address each starts a local
cluster on loopback with `workers` processes and ends it afterwards; with one it connects to that
scheduler (Dask) or cluster (Ray), whose workers must see the same files (the points' scenario files
and the project) at the same paths."""

from __future__ import annotations

import logging
import multiprocessing
import os
import sys
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

from sofntsm.study.job import Job, run_job

ENGINES = ("local", "dask", "ray")
EXTRAS = {"dask": ("distributed", "study-dask"), "ray": ("ray", "study-ray")}


class EngineUnavailable(RuntimeError):
    """The chosen engine's library is not installed (the message names the extra) or cannot start."""


def run_jobs(jobs: list[Job], engine: str = "local", workers: int = 1, address: str | None = None
             ) -> Iterator[tuple[int, dict]]:
    if not jobs:
        return iter(())
    if engine == "local":
        return _local(jobs, workers)
    module, extra = EXTRAS[engine]
    try:
        __import__(module)
    except ImportError:
        raise EngineUnavailable(f"the {engine} engine needs its extra: pip install 'sofntsm-hil[{extra}]'") from None
    return _dask(jobs, workers, address) if engine == "dask" else _ray(jobs, workers, address)


def _local(jobs: list[Job], workers: int) -> Iterator[tuple[int, dict]]:
    """concurrent.futures' process pool. Its workers come from a fork server: a fork of this process
    would copy the threads' locks of whatever runs beside the study (a progress bar, a Dask client),
    while the server's are clean; they get this process's sys.path and import the project once."""
    executor = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("forkserver"))
    try:
        pending = {executor.submit(run_job, job): i for i, job in enumerate(jobs)}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                yield pending.pop(future), future.result()
    finally:
        executor.shutdown(wait=True, cancel_futures=True)


def _dask(jobs: list[Job], workers: int, address: str | None) -> Iterator[tuple[int, dict]]:
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    try:
        if address is None:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                                   dashboard_address=None, silence_logs=logging.ERROR)
        client = Client(address or cluster)
    except OSError as error:
        if cluster is not None:
            cluster.close()
        raise EngineUnavailable(f"dask: cannot reach the scheduler {address or 'of the local cluster'}: {error}") from None
    try:
        futures = [client.submit(run_job, job, pure=False) for job in jobs]
        index = {future.key: i for i, future in enumerate(futures)}
        for future in as_completed(futures):
            yield index[future.key], future.result()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _ray(jobs: list[Job], workers: int, address: str | None) -> Iterator[tuple[int, dict]]:
    import ray

    # the workers import the project from where this process does
    runtime_env = {"env_vars": {"PYTHONPATH": os.pathsep.join(os.path.abspath(path) for path in sys.path)}}
    try:
        if address is None:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False, logging_level="ERROR",
                     runtime_env=runtime_env)
        else:
            ray.init(address=address, log_to_driver=False, logging_level="ERROR", runtime_env=runtime_env)
    except (ConnectionError, RuntimeError) as error:
        raise EngineUnavailable(f"ray: cannot start or reach the cluster {address or '(local)'}: {error}") from None
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(run_job)
        refs = [remote.remote(job) for job in jobs]
        index = {ref: i for i, ref in enumerate(refs)}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                yield index[ref], ray.get(ref)
    finally:
        ray.shutdown()
