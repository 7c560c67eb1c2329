"""`sofntsm tune`: Optuna's NSGA-II over a study's ranges; the Pareto front is the set of trials no
other dominates, the same trials on any worker count; an axis it cannot search is one line, exit 2."""

import pyarrow.parquet as pq

from sofntsm.study.tune import tune
from tests.study.studies import sofntsm, write_study

RANGES = """
[sampling]
seed = 4

[[axes]]
key = "controllers.sofntsm.alpha"
per_joint = true
uniform = { low = 2.0, high = 10.0 }

[[axes]]
key = "controllers.sofntsm.beta"
per_joint = true
log_uniform = { low = 10.0, high = 200.0 }
"""


def test_the_pareto_front_is_the_undominated_trials_on_any_worker_count(tmp_path):
    study = write_study(tmp_path, RANGES, scenario="paper.toml", controllers='["sofntsm"]')
    study.write_text(study.read_text().replace('controllers = ["sofntsm"]', 'controllers = ["sofntsm"]\nmetrics = ["iae", "isv"]'))
    one = tune(study, 6, workers=1, out_dir=tmp_path / "one")
    two = tune(study, 6, workers=2, out_dir=tmp_path / "two")
    assert one.trials.equals(two.trials) and one.pareto == two.pareto
    rows = pq.read_table(tmp_path / "two" / "trials.parquet").to_pylist()
    assert len(rows) == 6 and all(row["state"] == "complete" for row in rows)
    assert all(2.0 <= row["controllers.sofntsm.alpha"] <= 10.0 and 10.0 <= row["controllers.sofntsm.beta"] <= 200.0
               for row in rows)

    def dominated(row):
        return any(other["iae"] <= row["iae"] and other["isv"] <= row["isv"] and
                   (other["iae"] < row["iae"] or other["isv"] < row["isv"]) for other in rows)

    assert two.pareto == [row["trial"] for row in rows if not dominated(row)]
    assert f"({len(two.pareto)} of 6 trials)" in (tmp_path / "two" / "pareto.md").read_text()


def test_a_grid_axis_cannot_be_tuned(tmp_path):
    study = write_study(tmp_path, '[[axes]]\nkey = "model.m2"\nvalues = [1.0, 2.0]\n', scenario="paper.toml",
                        controllers='["sofntsm"]')
    result = sofntsm("tune", str(study), "--trials", "2", "--out", str(tmp_path / "out"))
    assert result.returncode == 2
    assert result.stderr.strip() == f"sofntsm tune: {study}: axes[0]: tune searches ranges: give uniform or log_uniform, not values"
