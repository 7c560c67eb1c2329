"""The application on top of the core and the bridge: the `sofntsm` command (cli, bus_commands),
run orchestration and run folders (run), Rerun traces (rerun_log, trace_writer) and reports (report)."""
