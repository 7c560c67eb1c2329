"""Where a study's runs execute: a local process pool (the default), a Dask cluster or a Ray cluster.
Each engine runs study.job.run_job on every job and yields (job index, result) as runs complete; the
caller orders them by point. Every worker process keeps one plant FMU across its runs. Dask and Ray
get the jobs a few to a task (study.chunks), the local pool one at a time (its round trip is short).

Dask and Ray are optional extras, imported only when chosen. Without --address each starts a local
cluster on loopback with `workers` processes and ends it afterwards; with one it connects to that
scheduler (Dask) or cluster (Ray), whose workers must see the same files (the points' scenario files
and the project) at the same paths."""

from __future__ import annotations

import logging
import math
import multiprocessing
import os
import sys
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from sofntsm.study.chunks import chunk_size, chunks, run_chunk
from sofntsm.study.job import Job, run_job

ENGINES = ("local", "dask", "ray")
EXTRAS = {"dask": ("distributed", "study-dask"), "ray": ("ray", "study-ray")}
DASK_WORKER_WAIT_S = 120.0  # how long a study waits for a scheduler without workers to get its first (s)


class EngineUnavailable(RuntimeError):
    """The chosen engine's library is not installed (the message names the extra) or cannot start."""


def run_jobs(jobs: list[Job], engine: str = "local", workers: int = 1, address: str | None = None
             ) -> Iterator[tuple[int, dict]]:
    if not jobs:
        return iter(())
    if engine == "local":
        return _local(jobs, workers)
    _require(engine)
    return _dask(jobs, workers, address) if engine == "dask" else _ray(jobs, workers, address)


BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def _local(jobs: list[Job], workers: int, function: Callable[[Job], dict] = run_job) -> Iterator[tuple[int, dict]]:
    """concurrent.futures' process pool, at most `workers` runs in flight. Its workers come from a
    fork server: a fork of this process would copy the locks of whatever threads run beside the study
    (a progress bar, a Dask client), the server's are clean; they get this process's sys.path.

    A worker process that dies (a crash in the FMU's C code, the OOM killer) breaks the whole pool:
    the runs then in flight are suspects, run again one at a time in a new pool; the one that breaks
    it alone is recorded as failed, the others get their results, and the study goes on."""
    # here, not at the top: the parser of every command imports this module (its ENGINES)
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    # one thread of BLAS per run, as Dask's nanny and Ray set for their workers: OpenBLAS's own
    # threads on top of the pool's processes only compete for the cores (on a loaded 2-core machine 2
    # workers ran slower than 1); set before the fork server starts (the workers inherit it); a user's wins
    for name in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(name, "1")
    queue = deque(range(len(jobs)))
    suspects: set[int] = set()
    while queue:
        executor = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("forkserver"))
        try:
            in_flight: dict = {}
            broken = False
            while (queue or in_flight) and not broken:
                while queue and len(in_flight) < (1 if suspects else workers):
                    i = queue.popleft()
                    in_flight[executor.submit(function, jobs[i])] = i
                done, _ = wait(in_flight, return_when=FIRST_COMPLETED)
                for future in done:
                    try:
                        result = future.result()
                    except BrokenProcessPool:
                        broken = True
                        break
                    i = in_flight.pop(future)
                    suspects.discard(i)
                    yield i, result
            if broken:
                lost = sorted(in_flight.values())
                if len(lost) == 1 and lost[0] in suspects:
                    suspects.discard(lost[0])
                    yield lost[0], worker_died(jobs[lost[0]])
                else:
                    suspects.update(lost)
                    queue.extendleft(reversed(lost))
        finally:
            executor.shutdown(wait=True, cancel_futures=True)


def _require(engine: str) -> None:
    module, extra = EXTRAS[engine]
    try:
        __import__(module)
    except ImportError:
        raise EngineUnavailable(f"the {engine} engine needs its extra: pip install 'sofntsm-hil[{extra}]'") from None


@contextmanager
def engine_session(engine: str, workers: int, address: str | None) -> Iterator[str | None]:
    """For a caller that sends several batches of jobs (tune): without an address, the local Dask
    cluster or local Ray is started once here and ended afterwards, instead of once per batch.
    Yields the address to give run_jobs (the local Dask cluster's scheduler, else `address`)."""
    if engine == "local" or address is not None:
        yield address
        return
    _require(engine)
    if engine == "dask":
        try:
            cluster = _dask_local_cluster(workers)
        except OSError as error:
            raise EngineUnavailable(f"dask: cannot start a local cluster: {error}") from None
        try:
            yield cluster.scheduler_address
        finally:
            cluster.close()
        return
    import ray

    _ray_init(workers, None)
    try:
        yield None
    finally:
        ray.shutdown()


def _dask_local_cluster(workers: int):
    import dask
    from distributed import LocalCluster

    # allowed-failures 0: a task whose worker dies is given up on at once and its jobs are sent again
    # alone, each once (as on Ray); Dask's default of 3 retried a chunk with a job that kills its
    # worker on three more workers, each restarted by its nanny (8 worker deaths for one bad job)
    with dask.config.set({"distributed.scheduler.worker-saturation": 1.0,
                          "distributed.scheduler.allowed-failures": 0}):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                            dashboard_address=None, silence_logs=logging.ERROR)


def _ray_init(workers: int, address: str | None) -> None:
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


def worker_died(job: Job) -> dict:
    return {"metrics": {}, "safe_stop": None, "wall_time_s": math.nan,
            "error": f"the worker process died running {job.scenario_file} with {job.controller}"}


def _dask(jobs: list[Job], workers: int, address: str | None, function: Callable[[Job], dict] = run_job,
          chunk: int | None = None) -> Iterator[tuple[int, dict]]:
    """The jobs in chunks (study.chunks), `chunk` jobs a task or as many as fit the cluster's threads.
    A task whose worker dies is given up on (KilledWorker; on the local cluster at the first death,
    a remote scheduler after its own allowed-failures) and each of its jobs is submitted once more
    alone; a job that kills that one too is recorded as failed. The local cluster's scheduler gives a worker no more tasks than it has threads
    (worker-saturation 1), so none share."""
    import distributed
    from distributed import Client, as_completed

    cluster = None
    try:
        if address is None:
            cluster = _dask_local_cluster(workers)
        client = Client(address or cluster)
    except OSError as error:
        if cluster is not None:
            cluster.close()
        raise EngineUnavailable(f"dask: cannot reach the scheduler {address or 'of the local cluster'}: {error}") from None
    try:
        if not client.scheduler_info()["workers"]:  # else the tasks would wait for one forever
            try:
                client.wait_for_workers(1, timeout=DASK_WORKER_WAIT_S)
            except TimeoutError:
                raise EngineUnavailable(f"dask: the scheduler {address} has no workers (none joined within "
                                        f"{DASK_WORKER_WAIT_S:g} s)") from None
        threads = sum(worker["nthreads"] for worker in client.scheduler_info()["workers"].values())
        size = chunk or chunk_size(len(jobs), max(workers, threads))
        sent: dict[str, tuple[tuple[int, ...], bool]] = {}  # future key: (job indices, the jobs' last try)

        def submit(indices: tuple[int, ...], last: bool):
            future = client.submit(run_chunk, function, [jobs[i] for i in indices], pure=False)
            sent[future.key] = (indices, last)
            return future

        completed = as_completed([submit(indices, False) for indices in chunks(list(range(len(jobs))), size)])
        for future in completed:
            indices, last = sent.pop(future.key)
            try:
                results = future.result()
            except distributed.KilledWorker:
                if not last:
                    for i in indices:
                        completed.add(submit((i,), True))
                    continue
                results = [worker_died(jobs[indices[0]])]
            yield from zip(indices, results)
    finally:
        if cluster is not None:
            # a nanny still restarting a killed worker fails the cluster's close (distributed asserts
            # on joining the process it has not started yet): let the workers come back first
            try:
                client.wait_for_workers(workers, timeout=30)
            except (TimeoutError, OSError):
                pass
        client.close()
        if cluster is not None:
            cluster.close()


def _ray(jobs: list[Job], workers: int, address: str | None, function: Callable[[Job], dict] = run_job,
         chunk: int | None = None) -> Iterator[tuple[int, dict]]:
    """The jobs in chunks (study.chunks), `chunk` jobs a task or as many as fit the cluster's CPUs.
    A worker that dies (killed, or a crash in the FMU's C code) has each job of its chunk retried
    once, alone, on a new worker (Ray's own retries are off: they would send the chunk whole); a job
    that kills its worker again is recorded as failed. Exceptions never end a task: run_job returns
    them as results."""
    import ray
    from ray.exceptions import WorkerCrashedError

    owned = not ray.is_initialized()  # else an engine_session holds it
    if owned:
        _ray_init(workers, address)
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(run_chunk)
        size = chunk or chunk_size(len(jobs), max(workers, int(ray.cluster_resources().get("CPU", 1))))
        sent: dict = {}  # object ref: (job indices, the jobs' last try)

        def submit(indices: tuple[int, ...], last: bool):
            ref = remote.remote(function, [jobs[i] for i in indices])
            sent[ref] = (indices, last)
            return ref

        pending = [submit(indices, False) for indices in chunks(list(range(len(jobs))), size)]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                indices, last = sent.pop(ref)
                try:
                    results = ray.get(ref)
                except WorkerCrashedError:
                    if not last:
                        pending += [submit((i,), True) for i in indices]
                        continue
                    results = [worker_died(jobs[indices[0]])]
                yield from zip(indices, results)
    finally:
        if owned:
            ray.shutdown()
