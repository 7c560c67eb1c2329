"""The same study gives the same table, value for value, on every engine and worker count."""

import importlib.util

import pytest

from sofntsm.study.sweep import sweep
from tests.study.studies import SMALL, table_without_wall_time, write_study


@pytest.fixture(scope="module")
def small_study(tmp_path_factory):
    return write_study(tmp_path_factory.mktemp("study"), SMALL)


@pytest.fixture(scope="module")
def local_one_worker(small_study, tmp_path_factory):
    out = tmp_path_factory.mktemp("local1") / "out"
    outcome = sweep(small_study, "local", 1, out_dir=out, progress=False)
    assert outcome.runs == 16 and outcome.ran == 16 and outcome.failures == 0
    return table_without_wall_time(out)


def test_the_table_has_a_row_per_point_and_controller_in_point_order(local_one_worker):
    table = local_one_worker
    assert table.column("point").to_pylist() == [p for p in range(8) for _ in range(2)]
    assert table.column("controller").to_pylist() == ["sofntsm", "mobayen"] * 8
    assert table.column("seed").to_pylist() == [1, 1, 2, 2] * 4
    assert table.column("plant.load_change.m2").to_pylist() == [1.5] * 8 + [2.5] * 8
    model_m2 = table.column("model.m2").to_pylist()
    assert all(1.0 <= value < 1.4 for value in model_m2) and len(set(model_m2)) == 2
    # the noise seed matters: the same values with another seed give another IAE
    iae = table.column("iae_joint1").to_pylist()
    assert iae[0] != iae[2] and all(value > 0 for value in iae)


@pytest.mark.parametrize("engine, workers, tasks_per_worker", [("local", 2, None), ("dask", 2, None), ("ray", 2, None),
                                                              ("dask", 2, 2), ("ray", 2, 2)])
def test_every_engine_gives_the_same_table(engine, workers, tasks_per_worker, small_study, local_one_worker, tmp_path,
                                           monkeypatch):
    module = {"local": "concurrent", "dask": "distributed", "ray": "ray"}[engine]
    if importlib.util.find_spec(module) is None:  # scripts/install.sh installs both extras: CI has them
        pytest.fail(f"{engine} is not installed: pip install -e '.[study-{engine}]'")
    if tasks_per_worker is not None:  # the 16 runs in chunks of 4, as a large study's would go
        from sofntsm.study import chunks

        monkeypatch.setattr(chunks, "TASKS_PER_WORKER", tasks_per_worker)
        assert chunks.chunk_size(16, workers) == 4
    sweep(small_study, engine, workers, out_dir=tmp_path / "out", progress=False)
    assert table_without_wall_time(tmp_path / "out").equals(local_one_worker)


def test_a_missing_extra_is_one_line_naming_it(monkeypatch):
    import sys

    from sofntsm.study.engines import EngineUnavailable, run_jobs
    from sofntsm.study.job import Job

    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed raises ImportError
    with pytest.raises(EngineUnavailable, match=r"pip install 'sofntsm-hil\[study-dask\]'"):
        run_jobs([Job("k", "x.toml", "sofntsm", ("iae",))], "dask", 1)


def test_a_dask_scheduler_without_workers_is_one_line_not_a_study_that_waits_forever(monkeypatch):
    if importlib.util.find_spec("distributed") is None:
        pytest.fail("dask is not installed: pip install -e '.[study-dask]'")
    import distributed

    from sofntsm.study import engines
    from sofntsm.study.job import Job

    monkeypatch.setattr(engines, "DASK_WORKER_WAIT_S", 1.0)
    with distributed.LocalCluster(n_workers=0, host="127.0.0.1", dashboard_address=None) as cluster:
        with pytest.raises(engines.EngineUnavailable, match=r"^dask: the scheduler tcp://127\.0\.0\.1:\d+ has no "
                                                             r"workers \(none joined within 1 s\)$"):
            list(engines.run_jobs([Job("k", "x.toml", "sofntsm", ("iae",))], "dask", 1, cluster.scheduler_address))
