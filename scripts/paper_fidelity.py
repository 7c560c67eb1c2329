"""Writes docs/paper_fidelity.md: every cell of Yi & Zhai's Table 4 beside the closest reading of the
paper's text, the difference and the reason, from runs made now.

Each reading is a scenario file scenarios/paper*.toml that changes one thing the paper leaves open;
all run with the direct loop (the plant FMU in-process, no drive limits). The reference motions of
scripts/paper_motions.py say what the paper's surfaces, gains and initial state allow without any
run. No parameter is tuned: the readings are the files, the gains are Tables 2 and 3.

    .venv/bin/python scripts/paper_fidelity.py            # writes the document
    .venv/bin/python scripts/paper_fidelity.py --check    # exit 1 if the shipped one differs
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "scripts")]

import paper_motions  # noqa: E402
from core.metrics import RunMetrics  # noqa: E402
from core.scenario import load_scenario  # noqa: E402
from plant_fmu.plant import PlantFmu  # noqa: E402
from sofntsm.paper_table import INDICES, PAPER_TABLE4, PAPER_TF_S, relative_difference  # noqa: E402
from sofntsm.run import PAPER_CONTROLLERS, run_direct  # noqa: E402

DOC = ROOT / "docs" / "paper_fidelity.md"
SCENARIOS = ROOT / "scenarios"
CLOSE = 0.01  # a reading within 1 % of the paper's value "matches" it
OTHER_TF = ("tf10",)  # readings of another tf: listed, never a cell's closest (Table 4 is for tf = 5 s)
OWN_MOTION = {"sofntsm": "SOFNTSM, σ ≡ 0 from t = 0", "mobayen": "Mobayen, on the global surface from t = 0"}
LABELS = {"sofntsm": "SOFNTSM (proposed)", "boukattaya": "Boukattaya et al. [22]", "mobayen": "Mobayen et al. [23]"}


@dataclass(frozen=True)
class Reading:
    key: str
    file: str  # in scenarios/
    changes: str
    controllers: tuple[str, ...]  # those whose run it changes; the others' runs are paper.toml's


READINGS = (
    Reading("paper", "paper.toml", "the project's reading: τ(0) = 0, payload step, Mobayen per joint, "
            "backward-difference q̈, 1 ms period, tf = 5 s", PAPER_CONTROLLERS),
    Reading("static_torque", "paper_static_torque.toml", "SOFNTSM starts from the static-equivalent torque",
            ("sofntsm",)),
    Reading("no_load", "paper_no_load.toml", "no payload step: m2 stays 1.5 kg", PAPER_CONTROLLERS),
    Reading("mobayen_scalar", "paper_mobayen_scalar.toml", "Mobayen's s Hᵀ literally: one scalar sliding variable",
            ("mobayen",)),
    Reading("levant", "paper_levant.toml", "SOFNTSM's q̈ from Levant's differentiator", ("sofntsm",)),
    Reading("period_0p1ms", "paper_period_0p1ms.toml", "control period 0.1 ms instead of 1 ms", PAPER_CONTROLLERS),
    Reading("tf10", "paper_tf10.toml", "tf = 10 s (not like for like with a 5 s table)", PAPER_CONTROLLERS),
)


def run_readings() -> dict[str, dict[str, RunMetrics]]:
    """{reading key: {controller: metrics}}; a reading that does not concern a controller shares its
    paper.toml run."""
    results: dict[str, dict[str, RunMetrics]] = {}
    with PlantFmu() as plant:
        for reading in READINGS:
            scenario = load_scenario(SCENARIOS / reading.file)
            results[reading.key] = {}
            for name in PAPER_CONTROLLERS:
                if name in reading.controllers:
                    run = run_direct(scenario, name, plant=plant)
                    if run.result.safe_stop or run.metrics is None:
                        raise RuntimeError(f"{reading.file}, {name}: {run.result.safe_stop}")
                    results[reading.key][name] = run.metrics
                else:
                    results[reading.key][name] = results["paper"][name]
    return results


def reference_motions() -> dict[str, dict]:
    """{motion: {"iae", "itae", "isv_load", "isv_no_load"}: arrays per joint}."""
    scenario = load_scenario(SCENARIOS / "paper.toml")
    motions = {
        "SOFNTSM, σ ≡ 0 from t = 0": paper_motions.sofntsm_sliding_motion(scenario),
        "SOFNTSM, s ≡ 0 from t = 0 (excluded by q̇(0))": paper_motions.sofntsm_linear_surface_motion(scenario),
        "Mobayen, on the global surface from t = 0": paper_motions.mobayen_surface_motion(scenario),
        "e ≡ 0 (the reference itself)": paper_motions.exact_tracking_motion(scenario),
    }
    return {label: {"iae": m.iae(), "itae": m.itae(),
                    "isv_load": paper_motions.isv_on_true_plant(scenario, m, payload_step=True),
                    "isv_no_load": paper_motions.isv_on_true_plant(scenario, m, payload_step=False)}
            for label, m in motions.items()}


def _pct(value: float, paper: float) -> str:
    return f"{100 * relative_difference(value, paper):+.1f} %"


def _value(index: str, joint: int, metrics: RunMetrics) -> float:
    return getattr(metrics.joints[joint - 1], index)


def _candidates(results, name: str, index: str, joint: int) -> list[tuple[str, float]]:
    """(reading, value) of the readings that change this controller's run, at Table 4's tf."""
    return [(r.key, _value(index, joint, results[r.key][name])) for r in READINGS
            if name in r.controllers and r.key not in OTHER_TF]


def _closest(results, name: str, index: str, joint: int) -> tuple[str, float]:
    paper = PAPER_TABLE4[name][index][joint - 1]
    return min(_candidates(results, name, index, joint), key=lambda kv: abs(relative_difference(kv[1], paper)))


def _cell(text: str) -> str:
    """Text for a Markdown table cell: a "|" (|e(t)|, say) would end the cell."""
    return text.replace("|", "\\|")


def _quote(file: str) -> str:
    """The scenario file's top comment, which quotes the sentence it reads."""
    lines = []
    for line in (SCENARIOS / file).read_text().splitlines():
        if not line.startswith("#"):
            break
        lines.append(line.lstrip("# ").rstrip())
    return " ".join(lines)


def _tracking_reason(name, index, joint, results, motions) -> str:
    paper = PAPER_TABLE4[name][index][joint - 1]
    base = _value(index, joint, results["paper"][name])
    if name == "sofntsm":
        ideal = motions["SOFNTSM, σ ≡ 0 from t = 0"][index][joint - 1]
        linear = motions["SOFNTSM, s ≡ 0 from t = 0 (excluded by q̇(0))"][index][joint - 1]
        static = _value(index, joint, results["static_torque"][name])
        text = (f"σ ≡ 0 from t = 0 gives {ideal:.4g} ({_pct(ideal, paper)}); our runs add a reaching phase: "
                f"τ(0) = 0 {base:.4g}, static-equivalent τ(0) {static:.4g}. ")
        if abs(relative_difference(ideal, paper)) < CLOSE:
            return text + ("The paper's value is the ideal sliding motion, as if its simulation were on σ = 0 "
                           "from t = 0; neither reading of τ(0) puts σ(0) at 0, and the difference is our "
                           "reaching phase.")
        best = min(value for _, value in _candidates(results, name, index, joint))
        if paper < best and paper < ideal:
            below = -relative_difference(best, ideal)
            ours = (f"our readings' reaching phases come at most {100 * below:.1f} % below it" if below > 0
                    else f"all our readings stay above it (the lowest by {-100 * below:.1f} %)")
            return text + (f"No reading reaches it: the paper's value lies {_pct(paper, ideal)[1:]} below the σ ≡ 0 "
                           f"motion, towards the s ≡ 0 motion ({linear:.4g}), which the stated q̇(0) excludes "
                           f"(s(0) ≠ 0), and {ours}. The paper's joint {joint} converged faster than its own "
                           "σ ≡ 0 motion from the stated initial state, by far more than a reaching phase of ours "
                           "does; no reading of the text we found explains that.")
        return text
    if name == "boukattaya":
        no_load = _value(index, joint, results["no_load"][name])
        text = (f"With the payload step {base:.4g} ({_pct(base, paper)}), "
                f"without it {no_load:.4g} ({_pct(no_load, paper)}). ")
        matches_no_load = abs(relative_difference(no_load, paper)) < CLOSE
        if matches_no_load and abs(relative_difference(base, paper)) >= CLOSE:
            final = results["paper"][name].joints[joint - 1].final_error_rad
            return text + ("The paper's value is the run without the payload step; with the step this controller "
                           f"keeps an error on this joint (|e(5 s)| = {final:.2g} rad) that the paper's does not.")
        if matches_no_load:
            return text + "The payload step hardly touches this joint's error: both plant readings match."
        return text
    surface = motions["Mobayen, on the global surface from t = 0"][index][joint - 1]
    scalar = _value(index, joint, results["mobayen_scalar"][name])
    text = (f"The global surface prescribes e(t) from t = 0 (s(0) = 0 by design): {surface:.4g}. Per joint {base:.4g} "
            f"({_pct(base, paper)}), literal scalar {scalar:.4g} ({_pct(scalar, paper)}). ")
    if min(base, scalar) < paper < max(base, scalar):
        return text + ("No reading reaches it: the per-joint reading holds every joint on the surface, so its "
                       "error is the surface's own motion whatever the gains, below the paper's; the scalar "
                       "reading leaves the direction orthogonal to H without feedback and lands above. The paper's "
                       "Mobayen left its surface, but not as far as the scalar reading does.")
    return text


def _isv_reason(name, joint, results, motions) -> str:
    paper = PAPER_TABLE4[name]["isv"][joint - 1]
    load = _value("isv", joint, results["paper"][name])
    no_load = _value("isv", joint, results["no_load"][name])
    exact = motions["e ≡ 0 (the reference itself)"]
    own = motions[OWN_MOTION[name]] if name in OWN_MOTION else None
    text = (f"With the payload step {load:.4g}, without {no_load:.4g}; following the reference exactly would cost "
            f"{exact['isv_load'][joint - 1]:.4g} and {exact['isv_no_load'][joint - 1]:.4g}")
    if own is not None:
        text += (f", the controller's own ideal motion ({OWN_MOTION[name]}) {own['isv_load'][joint - 1]:.4g} and "
                 f"{own['isv_no_load'][joint - 1]:.4g}: the runs spend what their motion needs")
    plant_keys = ("paper", "no_load", *OTHER_TF)
    spread = max(abs(relative_difference(value, load)) for key, value in _candidates(results, name, "isv", joint)
                 if key not in plant_keys)
    text += (f". The other readings move it by at most {100 * spread:.1f} %; the plant reading decides it "
             "(ISV is mostly the gravity torque held at the final pose, 3 of the 5 s at m2 = 2.0 kg with the step). ")
    if min(load, no_load) < paper < max(load, no_load):
        fraction = (paper - no_load) / (load - no_load)
        text += (f"The paper's value lies {100 * fraction:.0f} % of the way from the run without the step to the run "
                 "with it: no reading reaches it.")
    elif paper < min(load, no_load):
        text += (f"The paper's value is below even the run without the step ({_pct(no_load, paper)}): with the "
                 "error this controller's law gives, no reading spends that little.")
    return text


def _cell_table(name, results, motions) -> list[str]:
    lines = ["| index | joint | paper | paper.toml | closest reading | its value | difference | reason |",
             "| --- | ---: | ---: | ---: | --- | ---: | ---: | --- |"]
    for index, title in INDICES:
        for joint in (1, 2):
            paper = PAPER_TABLE4[name][index][joint - 1]
            key, value = _closest(results, name, index, joint)
            base = _value(index, joint, results["paper"][name])
            reason = (_isv_reason(name, joint, results, motions) if index == "isv"
                      else _tracking_reason(name, index, joint, results, motions))
            lines.append(f"| {title} | {joint} | {paper:g} | {base:.4g} ({_pct(base, paper)}) | `{key}` | "
                         f"{value:.4g} | {_pct(value, paper)} | {_cell(reason)} |")
    return lines


def _headline(results) -> list[str]:
    cells = []
    for name in PAPER_CONTROLLERS:
        for index, title in INDICES:
            for joint in (1, 2):
                key, value = _closest(results, name, index, joint)
                difference = relative_difference(value, PAPER_TABLE4[name][index][joint - 1])
                cells.append((f"{name} {title.split()[0]} J{joint}", key, difference))
    matched = [c for c in cells if abs(c[2]) < CLOSE]
    near = [c for c in cells if CLOSE <= abs(c[2]) < 0.1]
    far = [c for c in cells if abs(c[2]) >= 0.1]

    def listed(group):
        return ", ".join(f"{cell} (`{key}`, {100 * d:+.1f} %)" for cell, key, d in group) or "none"

    return ["## Headline", "",
            f"- Within {100 * CLOSE:g} % of the paper under some reading: {len(matched)} of {len(cells)} cells: "
            f"{listed(matched)}.",
            f"- Within 10 %: {len(near)} more: {listed(near)}.",
            f"- No reading within 10 %: {len(far)}: {listed(far)}.", ""]


def document(results: dict[str, dict[str, RunMetrics]], motions: dict[str, dict]) -> str:
    out = ["# The paper's Table 4 and this project's, cell by cell", "",
           "Generated by `scripts/paper_fidelity.py` from runs made when it ran (direct loop, plant FMU "
           "in-process, no drive limits); do not edit by hand. `tests/paper/test_fidelity.py` checks that this file "
           "is what the script writes now. No parameter is tuned to a number: each reading is a scenario file "
           f"that reads one sentence of the paper differently. Table 4 is for tf = {PAPER_TF_S:g} s; IAE in rad·s, "
           "ITAE in rad·s², ISV in N²·m²·s; difference = (project − paper) / paper.", "",
           *_headline(results), "## The readings", "",
           "| key | file | changes | runs it changes | the sentence it reads |",
           "| --- | --- | --- | --- | --- |"]
    out += [f"| `{r.key}` | `scenarios/{r.file}` | {r.changes} | {', '.join(r.controllers)} | "
            f"{_cell(_quote(r.file)) if r.key != 'paper' else 'Section 4 as README.md and EQUATIONS.md read it'} |"
            for r in READINGS]
    out += ["", f"Readings of another tf ({', '.join(f'`{k}`' for k in OTHER_TF)}) are listed below but never taken as "
            "a cell's closest: Table 4 is for tf = 5 s, and a longer run only adds the tail of every index.", "",
            "## Reference motions (no controller run)", "",
            "What the paper's surfaces, gains (Tables 2, 3) and initial state give if a controller held the "
            "motion exactly from t = 0 (`scripts/paper_motions.py`), and the ISV the true arm needs to follow it.", "",
            "| motion | IAE J1 | IAE J2 | ITAE J1 | ITAE J2 | ISV J1, step | ISV J2, step | ISV J1, no step "
            "| ISV J2, no step |",
            "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for label, m in motions.items():
        cells = [f"{m[key][j]:.4g}" for key in ("iae", "itae", "isv_load", "isv_no_load") for j in (0, 1)]
        out.append(f"| {label} | " + " | ".join(cells) + " |")
    out += ["", "## Every reading", "", "Value (difference from the paper); a reading repeats paper.toml's run for a "
            "controller it does not change.", "",
            "| reading | controller | IAE J1 | IAE J2 | ITAE J1 | ITAE J2 | ISV J1 | ISV J2 |",
            "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for reading in READINGS:
        for name in reading.controllers:
            values = [(_value(i, j, results[reading.key][name]), PAPER_TABLE4[name][i][j - 1])
                      for i, _ in INDICES for j in (1, 2)]
            cells = [f"{value:.4g} ({_pct(value, paper)})" for value, paper in values]
            out.append(f"| `{reading.key}` | {name} | " + " | ".join(cells) + " |")
    out += ["", "## Cell by cell", ""]
    for name in PAPER_CONTROLLERS:
        out += [f"### {LABELS[name]}", "", *_cell_table(name, results, motions), ""]
    return "\n".join(out).rstrip() + "\n"


def generate() -> str:
    return document(run_readings(), reference_motions())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare with the shipped document instead of writing")
    args = parser.parse_args(argv)
    text = generate()
    if args.check:
        if DOC.read_text() != text:
            print(f"{DOC.relative_to(ROOT)} is not what scripts/paper_fidelity.py writes now: rerun it",
                  file=sys.stderr)
            return 1
        return 0
    DOC.write_text(text)
    print(f"written: {DOC.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
