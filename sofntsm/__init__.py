"""The application on top of the core and the bridge: the `sofntsm` command (cli, bus_commands),
run orchestration and run folders (run), Rerun traces (rerun_log, rerun_blueprint, rerun_sink, trace_writer)
and reports (report), the figures both draw (figures)."""
