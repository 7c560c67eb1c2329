"""A stand-in for study.job.run_job (imported by the pool's workers): a job for the controller "die"
ends its worker process at once, as a crash in the FMU's C code would; the others echo their key."""

import os


def run_or_die(job) -> dict:
    if job.controller == "die":
        os._exit(70)
    return {"metrics": {}, "safe_stop": None, "error": None, "wall_time_s": 0.0, "echo": job.key}
