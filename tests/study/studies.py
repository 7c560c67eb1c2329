"""Small study files for the tests: 0.2 s points of the paper scenarios."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq

SCENARIOS = Path(__file__).parents[2] / "scenarios"


def write_study(folder: Path, body: str, name: str = "study", scenario: str = "paper_noise.toml",
                controllers: str = '["sofntsm", "mobayen"]', duration_s: float = 0.2) -> Path:
    path = folder / f"{name}.toml"
    path.write_text(f'[study]\nname = "{name}"\nscenario = "{SCENARIOS / scenario}"\ncontrollers = {controllers}\n'
                    f'\n[fixed]\n"scenario.duration_s" = {duration_s}\n\n{body}')
    return path


SMALL = """
[sampling]
samples = 2
seed = 3

[[axes]]
key = "plant.load_change.m2"
values = [1.5, 2.5]

[[axes]]
key = "model.m2"
uniform = { low = 1.0, high = 1.4 }

[repetitions]
seeds = [1, 2]
"""  # 2 x 2 draws x 2 seeds = 8 points, 16 runs with 2 controllers


def sofntsm(*args: str, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sofntsm.cli", *args], capture_output=True, text=True,
                          timeout=600, **kwargs)


def table_without_wall_time(out_dir: Path):
    return pq.read_table(out_dir / "results.parquet").drop(["wall_time_s"])
