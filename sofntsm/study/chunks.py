"""Runs sent to a cluster several to a task: each Dask or Ray task costs a round trip through the
scheduler (tens of ms on a loaded machine), which a point of 0.2 s of wall time cannot carry alone.
A chunk is a few consecutive jobs run one after the other by one worker (and its plant FMU); the
chunks stay small enough that every worker gets several of them, so that the progress bar and the
journal (written as each chunk's results arrive) still move often and the last chunks end together.

A chunk lost with its worker is not sent whole again: each of its jobs is sent alone, once, so the
job that kills its worker is found and recorded, and the others get their results."""

from __future__ import annotations

from collections.abc import Callable

from sofntsm.study.job import Job

TASKS_PER_WORKER = 8  # at least this many chunks per worker, for the progress bar and the tail
MAX_CHUNK = 8  # jobs; a chunk of 5 s points is done in a few seconds


def chunk_size(n_jobs: int, workers: int) -> int:
    """Jobs per chunk: 1 for a small study, else as many as leave TASKS_PER_WORKER chunks a worker."""
    return max(1, min(MAX_CHUNK, n_jobs // (max(1, workers) * TASKS_PER_WORKER)))


def chunks(indices: list[int], size: int) -> list[tuple[int, ...]]:
    return [tuple(indices[start:start + size]) for start in range(0, len(indices), size)]


def run_chunk(function: Callable[[Job], dict], jobs: list[Job]) -> list[dict]:
    """A task of the cluster: the jobs in order, one result each (function never raises)."""
    return [function(job) for job in jobs]
