"""A bus run's report (the dict a bus master's report() gives) as a few human-readable lines."""

from __future__ import annotations


def format_report(report: dict) -> str:
    """The report as a few human-readable lines (per bus, for an arm on several buses)."""
    if "buses" in report:  # bridge.multibus: each bus's report by name, the drives' reports by bus
        drives = report.get("drives") or {}
        return "\n".join(format_report({**bus, **({"drives": drives[name]} if name in drives else {})})
                         for name, bus in report["buses"].items())
    lines = [f"bus {report['bus']}, {report['mode']}, actuation {report['actuation']}, {report['periods']} periods"]
    c, m = report["configured_load"], report["measured_load"]
    rate = f"{c['bitrate'] / 1e3:g} kbit/s" + (f", CAN FD data {c['data_bitrate'] / 1e6:g} Mbit/s" if "data_bitrate" in c else "")
    lines.append(f"  bus load: configured {c['frames_per_s']:.0f} frames/s = {c['percent_worst_case']:.1f} % of "
                 f"{rate} (worst-case stuffing); measured {m['frames_per_s']:.0f} frames "
                 f"per {m['per']} = {m['percent_worst_case']:.1f} %")
    ignored = {k: v for k, v in report["ignored_frames"].items() if v}
    lines.append(f"  ignored frames: {ignored or 'none'}")
    received = report.get("frames_received")
    if received:
        rejected = {k: v for k, v in received["rejected"].items() if v}
        lines.append(f"  frames received: {received['total']}, handled {received['handled']}"
                     + (f", rejected (stopped the run) {rejected}" if rejected else ""))
    drives = report.get("drives")
    if isinstance(drives, dict) and "wire" in drives:
        wire = {k: v for k, v in drives["wire"].items() if v}
        lines.append(f"  drives: {drives.get('syncs', '?')} SYNCs, {len(drives.get('faults', []))} faults, "
                     f"ignored frames: {wire or 'none'}")
    timing = report["timing"]
    for name, stats in timing.items():
        if isinstance(stats, dict) and stats:
            lines.append(f"  {name.replace('_', ' ')}: p50 {stats['p50_us']:.0f} us, p99 {stats['p99_us']:.0f} us, "
                         f"max {stats['max_us']:.0f} us")
    if "deadline_misses" in timing:
        lines.append(f"  deadline misses: {timing['deadline_misses']}")
    if "real_time_factor" in timing:
        lines.append(f"  {timing['real_time_factor']:.1f}x real time ({timing['wall_clock_s']:.2f} s wall clock)")
    return "\n".join(lines)
