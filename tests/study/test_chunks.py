"""Runs go to a cluster several to a task, yet every worker gets several tasks, and a chunk holds
consecutive jobs so that the results come in point order per task."""

import pytest

from sofntsm.study.chunks import MAX_CHUNK, TASKS_PER_WORKER, chunk_size, chunks, run_chunk


@pytest.mark.parametrize("n_jobs, workers", [(1, 1), (16, 2), (48, 2), (200, 2), (10_000, 2), (48, 1), (48, 64)])
def test_every_worker_gets_several_chunks_of_at_most_the_cap(n_jobs, workers):
    size = chunk_size(n_jobs, workers)
    assert 1 <= size <= MAX_CHUNK
    if size > 1:
        assert len(chunks(list(range(n_jobs)), size)) >= workers * TASKS_PER_WORKER


def test_a_small_study_goes_one_job_a_task_and_a_large_one_in_chunks():
    assert chunk_size(16, 2) == 1  # 16 runs: 8 a worker, no chunk
    assert chunk_size(48, 2) == 3  # the bench's 48 paper points
    assert chunk_size(10_000, 2) == MAX_CHUNK


def test_chunks_cover_every_job_once_in_order():
    indices = [4, 0, 7, 2, 9, 1, 3]
    parts = chunks(indices, 3)
    assert parts == [(4, 0, 7), (2, 9, 1), (3,)]


def test_a_chunk_runs_its_jobs_in_order():
    assert run_chunk(lambda job: {"echo": job}, ["a", "b", "c"]) == [{"echo": "a"}, {"echo": "b"}, {"echo": "c"}]
