"""A point that fails is recorded with its reason and never ends the study; bad study input is one
line naming the file and the key, with exit code 2; each point's scenario file runs alone."""

import json

import pytest

from tests.study.studies import SCENARIOS, sofntsm, table_without_wall_time, write_study

DIVERGING = """
"plant.m2" = 1e-6

[[axes]]
key = "plant.J2"
values = [5.0, 0.0]
"""  # [fixed] link 2 of 1 mg; without a rotor inertia (J2 = 0) the plant's state becomes non-finite in its first steps


def test_a_failing_point_is_recorded_with_its_reason_and_the_others_run(tmp_path):
    study = write_study(tmp_path, DIVERGING, scenario="paper.toml", controllers='["sofntsm"]')
    result = sofntsm("sweep", str(study), "--out", str(tmp_path / "out"), "--workers", "2")
    assert result.returncode == 0, result.stderr
    assert "2 runs (2 on local), 1 failed" in result.stdout
    rows = table_without_wall_time(tmp_path / "out").to_pylist()
    assert [row["plant.J2"] for row in rows] == [5.0, 0.0]
    assert rows[0]["error"] is None and rows[0]["safe_stop"] is None and rows[0]["iae_joint1"] > 0
    assert rows[1]["error"] is None and "non-finite" in rows[1]["safe_stop"]  # the plant's failure: a safe stop
    summary = (tmp_path / "out" / "summary.md").read_text()
    assert "| sofntsm | 2 | 1 | 50.0% |" in summary and "non-finite" in summary


def test_a_point_scenario_file_reruns_alone_with_the_same_metrics(tmp_path):
    study = write_study(tmp_path, DIVERGING, scenario="paper_noise.toml", controllers='["mobayen"]')
    assert sofntsm("sweep", str(study), "--out", str(tmp_path / "out")).returncode == 0
    row = table_without_wall_time(tmp_path / "out").to_pylist()[0]
    alone = sofntsm("run", str(tmp_path / "out" / row["scenario_file"]), "--controller", "mobayen", "--bus", "direct",
                    "--rerun", "none", "--out", str(tmp_path / "alone"))
    assert alone.returncode == 0, alone.stderr
    metrics = json.loads((tmp_path / "alone" / "metrics.json").read_text())["metrics"]
    assert metrics["iae"]["joint1"] == row["iae_joint1"] and metrics["isv"]["joint2"] == row["isv_joint2"]


@pytest.mark.parametrize("axis, names", [
    ('key = "plant.mass2"\nvalues = [1.0]', ("points/", "plant.mass2: unknown key")),
    ('key = "plant.m2"\nvalues = [1.5, -1.0]', ("points/", "plant.m2: must be >= 1e-06 (the FMU's min), got -1.0")),
    ('key = "controllers.sofntsm.alpha"\nvalues = [3.0]', ("points/", "controllers.sofntsm.alpha: expected an array")),
    ('key = "plant.q0[2]"\nvalues = [1.0]', ("study.toml: axes[0].key:", "plant.q0 has 2 elements")),
    ('key = "plant..m2"\nvalues = [1.0]', ("study.toml: axes[0].key:", "not a dotted scenario key")),
    ('key = "model.m2"\nuniform = { low = 2.0, high = 1.0 }', ("study.toml: axes[0].uniform.high:", "must be > low")),
    ('key = "plant.load_change"\nvalues = [{ m2 = 2.0 }]', ("study.toml: axes[0].values[0]:", "a table")),
])
def test_a_bad_axis_is_one_line_naming_file_and_key_with_exit_2(tmp_path, axis, names):
    study = write_study(tmp_path, f"[sampling]\nsamples = 2\n\n[[axes]]\n{axis}\n", scenario="paper.toml")
    result = sofntsm("sweep", str(study), "--out", str(tmp_path / "out"))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sofntsm sweep: ")
    for name in names:
        assert name in lines[0]
    assert not (tmp_path / "out" / "results").exists()  # nothing ran


@pytest.mark.parametrize("engine, workers, chunk", [("local", 1, None), ("local", 2, None), ("dask", 2, 1),
                                                   ("ray", 2, 1), ("dask", 2, 3), ("ray", 2, 3)])
def test_a_run_that_kills_its_worker_process_is_recorded_and_the_others_complete(engine, workers, chunk):
    from sofntsm.study import engines
    from sofntsm.study.job import Job
    from tests.study.crashing import run_or_die

    jobs = [Job(f"k{i}", f"p{i}.toml", "die" if i == 3 else "sofntsm", ("iae",)) for i in range(7)]
    if engine == "local":
        results = dict(engines._local(jobs, workers, function=run_or_die))
    else:
        run = engines._dask if engine == "dask" else engines._ray
        results = dict(run(jobs, workers, None, function=run_or_die, chunk=chunk))  # 3: job 3 shares a task
    assert sorted(results) == list(range(7))
    assert results[3]["error"] == "the worker process died running p3.toml with die"
    assert all(results[i]["echo"] == f"k{i}" and results[i]["error"] is None for i in range(7) if i != 3)


@pytest.mark.parametrize("engine, workers, chunk", [("local", 2, None), ("dask", 2, 3), ("ray", 2, 3)])
def test_a_job_that_kills_its_worker_is_tried_twice_in_all(engine, workers, chunk, tmp_path):
    """Once in its chunk, once alone: not again on every worker a nanny restarts (with Dask's
    default allowed-failures of 3 the chunk was retried three more times first)."""
    from sofntsm.study import engines
    from sofntsm.study.job import Job
    from tests.study.crashing import run_or_die

    tries = tmp_path / "tries.txt"
    jobs = [Job(f"k{i}", str(tries) if i == 1 else f"p{i}.toml", "die-counted" if i == 1 else "sofntsm",
                ("iae",)) for i in range(4)]
    if engine == "local":
        results = dict(engines._local(jobs, workers, function=run_or_die))
    else:
        run = engines._dask if engine == "dask" else engines._ray
        results = dict(run(jobs, workers, None, function=run_or_die, chunk=chunk))
    assert results[1]["error"] == f"the worker process died running {tries} with die-counted"
    pids = tries.read_text().split()
    assert len(pids) == 2, pids
    assert all(results[i]["echo"] == f"k{i}" for i in (0, 2, 3))


def test_a_missing_base_scenario_names_the_study_key(tmp_path):
    study = write_study(tmp_path, "", scenario="no_such_scenario.toml")
    result = sofntsm("sweep", str(study), "--out", str(tmp_path / "out"))
    assert result.returncode == 2
    assert result.stderr.strip() == (f"sofntsm sweep: {study}: study.scenario: "
                                     f"{SCENARIOS / 'no_such_scenario.toml'}: no such file")


@pytest.mark.parametrize("engine, workers, chunk", [("local", 1, None), ("local", 2, None), ("dask", 2, 1),
                                                   ("ray", 2, 1), ("dask", 2, 3), ("ray", 2, 3)])
def test_a_worker_killed_mid_run_has_its_run_retried_once_and_completed(engine, workers, chunk, tmp_path):
    import os
    import signal
    import threading
    import time

    from sofntsm.study import engines
    from sofntsm.study.job import Job
    from tests.study.crashing import run_or_wait_to_be_killed

    marker = tmp_path / "worker.pid"
    jobs = [Job(f"k{i}", str(marker) if i == 2 else f"p{i}.toml", "kill-me" if i == 2 else "sofntsm", ("iae",))
            for i in range(6)]
    killed = []

    def kill_the_worker():
        deadline = time.monotonic() + 300
        while not marker.exists() and time.monotonic() < deadline:
            time.sleep(0.02)
        pid = int(marker.read_text())
        os.kill(pid, signal.SIGKILL)  # the worker process running job 2, started by this test's engine
        killed.append(pid)

    def run_all():
        if engine == "local":
            results.update(engines._local(jobs, workers, function=run_or_wait_to_be_killed))
        else:
            run = engines._dask if engine == "dask" else engines._ray
            results.update(run(jobs, workers, None, function=run_or_wait_to_be_killed, chunk=chunk))

    results: dict = {}
    killer = threading.Thread(target=kill_the_worker, daemon=True)
    killer.start()
    # in a thread of its own, so that an engine that never returns fails this test, not the suite:
    # once, at a load average of 10, the Dask case hung with the cluster's worker processes gone
    runner = threading.Thread(target=run_all, daemon=True)
    runner.start()
    runner.join(timeout=300)
    assert not runner.is_alive(), f"{engine}: no end 300 s after the start"
    killer.join(timeout=10)
    assert killed, "the worker was never killed"
    assert sorted(results) == list(range(6))
    assert all(results[i]["error"] is None and results[i]["echo"] == f"k{i}" for i in range(6))
    assert results[2]["pid"] != killed[0]  # the retry ran in another process
