"""Notes a comparison table carries beside a controller: its run was clamped or ended in its safe state,
so its indices are not those of the controller's own law running to the end."""

from __future__ import annotations

from collections.abc import Mapping


def run_note(summary: Mapping) -> str | None:
    """The note for one run from its summary (sofntsm.run.run_summary, metrics.json): why it stopped,
    how many periods' torque commands were clamped to the torque limit; None for a clean run."""
    parts = []
    if summary.get("safe_stop"):
        parts.append(f"ended in its safe state ({summary['safe_stop']}); indices up to there")
    clamped = summary.get("clamped_commands") or 0
    if clamped:
        duration_s, period_s = summary.get("duration_s"), summary.get("period_s")
        of = f" of {round(duration_s / period_s)}" if duration_s and period_s else ""
        isv_of = "applied" if summary.get("isv_signal") == "tau_applied" else "commanded"
        parts.append(f"torque clamped to the limit in {clamped}{of} periods (ISV is of the {isv_of} torque)")
    return "; ".join(parts) or None


def comparison_marks(summaries: Mapping[str, Mapping]) -> dict[str, str]:
    """{controller: note} for the runs of a comparison that have one."""
    return {name: note for name, summary in summaries.items() if (note := run_note(summary))}
