"""`sofntsm tune`: Optuna's NSGA-II over a study's ranges; the Pareto front is the set of trials no
other dominates, the same trials on any worker count and engine; the chosen gains a scenario file;
a tuning killed mid-way resumes from its journal; an axis it cannot search is one line, exit 2."""

import importlib.util
import math
import os
import signal
import subprocess
import sys
import time

import pyarrow.parquet as pq
import pytest

from core.scenario import load_scenario

from sofntsm.study.tune import tune
from tests.study.studies import SCENARIOS, sofntsm, write_study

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
    assert f"({len(two.pareto)} of 6 trials, 0 failed)" in (tmp_path / "two" / "pareto.md").read_text()


def test_a_grid_axis_cannot_be_tuned(tmp_path):
    study = write_study(tmp_path, '[[axes]]\nkey = "model.m2"\nvalues = [1.0, 2.0]\n', scenario="paper.toml",
                        controllers='["sofntsm"]')
    result = sofntsm("tune", str(study), "--trials", "2", "--out", str(tmp_path / "out"))
    assert result.returncode == 2
    assert result.stderr.strip() == f"sofntsm tune: {study}: axes[0]: tune searches ranges: give uniform or log_uniform, not values"


def two_objectives(tmp_path):
    study = write_study(tmp_path, RANGES, scenario="paper.toml", controllers='["sofntsm"]')
    study.write_text(study.read_text().replace('controllers = ["sofntsm"]', 'controllers = ["sofntsm"]\nmetrics = ["iae", "isv"]'))
    return study


def test_the_chosen_gains_are_the_fronts_compromise_as_a_controllers_table(tmp_path):
    outcome = tune(two_objectives(tmp_path), 6, workers=2, out_dir=tmp_path / "out")
    rows = {row["trial"]: row for row in outcome.trials.to_pylist()}
    front = [rows[number] for number in outcome.pareto]
    scaled = {}
    for row in front:  # each objective over the front to [0, 1], the distance to the ideal corner
        parts = []
        for name in ("iae", "isv"):
            low, high = min(r[name] for r in front), max(r[name] for r in front)
            parts.append((row[name] - low) / (high - low) if high > low else 0.0)
        scaled[row["trial"]] = math.hypot(*parts)
    assert outcome.chosen == min(scaled, key=lambda number: (scaled[number], number))
    text = (tmp_path / "out" / "gains.toml").read_text()
    assert "[controllers.sofntsm]" in text and "include = " in text
    gains = load_scenario(tmp_path / "out" / "gains.toml")
    chosen = rows[outcome.chosen]
    options = gains.controller_options["sofntsm"]
    assert options.alpha == (chosen["controllers.sofntsm.alpha"],) * 2
    assert options.beta == (chosen["controllers.sofntsm.beta"],) * 2
    base = load_scenario(SCENARIOS / "paper.toml")
    assert gains.duration_s == base.duration_s != 0.2  # the base's: the study's [fixed] is not a gain
    assert f"| {outcome.chosen} (chosen) |" in (tmp_path / "out" / "pareto.md").read_text()


def completed_trials(journal) -> list:
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    try:
        search = optuna.load_study(study_name="study", storage=JournalStorage(JournalFileBackend(str(journal))))
    except (KeyError, ValueError, OSError):  # not created yet, or a line half written
        return []
    return [trial for trial in search.trials if trial.state.name == "COMPLETE"]


def test_a_killed_tuning_resumes_keeping_its_trials_up_to_the_total(tmp_path):
    # enough trials that the kill lands before the end even when reading the journal is slow (a loaded machine)
    total = 20
    study = two_objectives(tmp_path)
    out = tmp_path / "out"
    # its own session: the kill reaches the tuning and its pool workers, nothing else
    process = subprocess.Popen([sys.executable, "-m", "sofntsm.cli", "tune", str(study), "--trials", str(total),
                                "--workers", "1", "--out", str(out)], start_new_session=True,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 300
        while len(completed_trials(out / "optuna.journal")) < 3:
            assert process.poll() is None, "the tuning ended before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.05)
    finally:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
    before = {trial.number: (trial.params, trial.values) for trial in completed_trials(out / "optuna.journal")}
    assert 3 <= len(before) < total and not (out / "trials.parquet").exists()

    again = sofntsm("tune", str(study), "--trials", str(total), "--workers", "1", "--out", str(out))
    assert again.returncode == 2 and "--resume" in again.stderr  # never silently over an earlier tuning

    resumed = sofntsm("tune", str(study), "--trials", str(total), "--workers", "1", "--out", str(out), "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert f"{total} trials ({total - len(before)} on local, {len(before)} kept from before)" in resumed.stdout
    rows = pq.read_table(out / "trials.parquet").to_pylist()
    assert [row["trial"] for row in rows] == list(range(total)) and all(row["state"] == "complete" for row in rows)
    for number, (params, values) in before.items():
        assert {key: rows[number][key] for key in params} == params
        assert [rows[number]["iae"], rows[number]["isv"]] == values
    # NSGA-II's first generation: the resumed tuning drew what one in one go does
    whole = tune(study, total, workers=1, out_dir=tmp_path / "whole")
    assert whole.trials.equals(pq.read_table(out / "trials.parquet"))


@pytest.mark.parametrize("drawn", [0, 1], ids=["before its first draw", "between its draws"])
def test_a_trial_stopped_before_it_had_drawn_all_draws_on_resume_what_it_would_have(tmp_path, drawn):
    # the kill's narrow windows after Optuna's ask: the journal holds a RUNNING trial with none or
    # some of its parameters (made here as the tuning would, with the sampler it seeds per trial)
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    from sofntsm.study.tune import SEED_STRIDE

    study = two_objectives(tmp_path)
    out = tmp_path / "out"
    tune(study, 2, workers=1, out_dir=out)
    search = optuna.load_study(study_name="study", storage=JournalStorage(JournalFileBackend(str(out / "optuna.journal"))))
    search.sampler = optuna.samplers.NSGAIISampler(seed=4 * SEED_STRIDE + 2)
    trial = search.ask()
    if drawn:  # alpha drawn, beta not
        trial.suggest_float("controllers.sofntsm.alpha", 2.0, 10.0)
    assert trial.number == 2 and len(search.trials[2].params) == drawn
    resumed = tune(study, 4, workers=1, out_dir=out, resume=True)
    whole = tune(study, 4, workers=1, out_dir=tmp_path / "whole")
    assert [row["state"] for row in resumed.trials.to_pylist()] == ["complete"] * 4
    assert resumed.trials.equals(whole.trials)


def test_a_journal_of_another_search_is_refused(tmp_path):
    study = two_objectives(tmp_path)
    tune(study, 1, out_dir=tmp_path / "out")
    study.write_text(study.read_text().replace("high = 10.0", "high = 12.0"))
    result = sofntsm("tune", str(study), "--trials", "2", "--out", str(tmp_path / "out"), "--resume")
    assert result.returncode == 2 and "is of another search" in result.stderr


def test_trials_on_dask_are_the_local_pools(tmp_path):
    if importlib.util.find_spec("distributed") is None:  # scripts/install.sh installs the extra: CI has it
        pytest.fail("dask is not installed: pip install -e '.[study-dask]'")
    study = two_objectives(tmp_path)
    local = tune(study, 4, workers=2, out_dir=tmp_path / "local")
    dask = tune(study, 4, workers=2, out_dir=tmp_path / "dask", engine="dask")
    assert dask.trials.equals(local.trials) and dask.chosen == local.chosen
