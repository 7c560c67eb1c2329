"""`sweep --keep-traces N`: the N worst runs (failed first, then by the first metric summed over the
joints) re-run with their traces into traces/KEY.rrd, the re-run checked against the table, the
files listed in the summary."""

import json

import numpy as np
import pytest

from tests.study.studies import sofntsm, table_without_wall_time, write_study

AXES = """
"plant.m2" = 1e-6

[[axes]]
key = "plant.J2"
values = [5.0, 0.0]

[[axes]]
key = "plant.load_change.m2"
values = [1.5, 3.0]
"""  # 4 points ([fixed] link 2 of 1 mg); J2 = 0 diverges in its third period (a safe stop with a trace): 2 fail


@pytest.fixture(scope="module")
def traced(tmp_path_factory):
    folder = tmp_path_factory.mktemp("traced")
    study = write_study(folder, AXES, scenario="paper.toml", controllers='["sofntsm"]')
    result = sofntsm("sweep", str(study), "--out", str(folder / "out"), "--workers", "2", "--keep-traces", "3")
    assert result.returncode == 0, result.stderr
    return study, folder / "out", result


def test_the_worst_runs_are_the_failed_then_the_largest_first_metric(traced):
    _, out, _ = traced
    rows = table_without_wall_time(out).to_pylist()
    failing = [row["key"] for row in rows if row["safe_stop"] or row["error"]]
    assert len(failing) == 2
    finished = [row for row in rows if not (row["safe_stop"] or row["error"])]
    worst_finished = max(finished, key=lambda row: row["iae_joint1"] + row["iae_joint2"])
    expected = failing + [worst_finished["key"]]
    assert sorted(path.name for path in (out / "traces").iterdir()) == sorted(f"{key}.rrd" for key in expected)
    summary = (out / "summary.md").read_text()
    listed = [line for line in summary.splitlines() if line.startswith("- `traces/")]
    assert [line.split("`")[1] for line in listed] == [f"traces/{key}.rrd" for key in expected]  # worst first
    assert all("the re-run's metrics equal the table's" in line for line in listed)


def test_a_kept_trace_is_its_point_run_alone(traced, tmp_path):
    from tests.rerun.rrd import scalar_series

    _, out, _ = traced
    rows = table_without_wall_time(out).to_pylist()
    finished = [row for row in rows if not (row["safe_stop"] or row["error"])]
    worst = max(finished, key=lambda row: row["iae_joint1"] + row["iae_joint2"])
    alone = sofntsm("run", str(out / worst["scenario_file"]), "--bus", "direct", "--rerun", "none",
                    "--out", str(tmp_path / "alone"))
    assert alone.returncode == 0, alone.stderr
    trace = np.genfromtxt(tmp_path / "alone" / "trace.csv", delimiter=",", names=True)
    for entity, column in (("/q/1", "q1"), ("/tau/2", "tau2")):
        np.testing.assert_array_equal(scalar_series(out / "traces" / f"{worst['key']}.rrd", entity)[1], trace[column])


def test_a_rerun_that_differs_from_the_table_is_reported(traced):
    study, out, _ = traced
    rows = table_without_wall_time(out).to_pylist()
    finished = [row for row in rows if not (row["safe_stop"] or row["error"])]
    worst = max(finished, key=lambda row: row["iae_joint1"] + row["iae_joint2"])
    stored = out / "results" / f"{worst['key']}.json"
    record = json.loads(stored.read_text())
    record["result"]["metrics"]["iae_joint1"] += 1.0  # as if the study had computed another value
    stored.write_text(json.dumps(record))
    again = sofntsm("sweep", str(study), "--out", str(out), "--resume", "--keep-traces", "3")
    assert again.returncode == 0, again.stderr
    line = next(line for line in (out / "summary.md").read_text().splitlines() if worst["key"] in line
                and line.startswith("- "))
    assert "**the re-run differs from the table**: iae_joint1" in line
    assert len(list((out / "traces").glob("*.rrd"))) == 3  # the earlier files replaced, not added to


def test_without_keep_traces_there_are_none(tmp_path):
    study = write_study(tmp_path, '[[axes]]\nkey = "plant.load_change.m2"\nvalues = [1.5]\n', scenario="paper.toml",
                        controllers='["sofntsm"]')
    assert sofntsm("sweep", str(study), "--out", str(tmp_path / "out")).returncode == 0
    assert not (tmp_path / "out" / "traces").exists()
    assert "traces/" not in (tmp_path / "out" / "summary.md").read_text()
