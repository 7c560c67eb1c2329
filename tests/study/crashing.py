"""Stand-ins for study.job.run_job (imported by the pool's workers). run_or_die: a job for the
controller "die" ends its worker process at once, as a crash in the FMU's C code would; the others
echo their key; a job for "die-counted" first appends a line to its scenario_file, so a test can
count how often it was tried. run_or_wait_to_be_killed: a job for the controller "kill-me" writes its worker's PID
to its scenario_file and waits there to be killed from outside (the OOM killer, a lost node); run
again after that, it finds the file and completes."""

import os
import time
from pathlib import Path


def run_or_die(job) -> dict:
    if job.controller == "die-counted":
        with open(job.scenario_file, "a") as tries:
            tries.write(f"{os.getpid()}\n")
    if job.controller in ("die", "die-counted"):
        os._exit(70)
    return {"metrics": {}, "safe_stop": None, "error": None, "wall_time_s": 0.0, "echo": job.key}


def run_or_wait_to_be_killed(job) -> dict:
    if job.controller == "kill-me":
        marker = Path(job.scenario_file)
        if not marker.exists():
            staging = marker.with_suffix(".partial")
            staging.write_text(str(os.getpid()))
            staging.rename(marker)
            time.sleep(120)  # killed before this ends
            return {"metrics": {}, "safe_stop": None, "error": "was not killed", "wall_time_s": 0.0, "echo": job.key}
    time.sleep(0.2)  # the others in flight too when the worker dies
    return {"metrics": {}, "safe_stop": None, "error": None, "wall_time_s": 0.0, "echo": job.key,
            "pid": os.getpid()}
