"""Opt-in record of where a test's time goes: JAX tracing, lowering and XLA compilation.

With ``HAFC_TEST_COMPILE_LOG=DIR`` set, each pytest process (and each xdist worker) writes
``DIR/<worker>.json``: per test, its wall time (setup + call + teardown) and the seconds JAX's own
monitoring events report for tracing (``jaxpr_trace_duration``), lowering to MLIR and the backend
compile (which includes reading JAX's persistent compilation cache), with the counts of
compilations and of cache hits, and the name and seconds of each compile of 1 s or more
(``big``). Compilations inside CLI subprocesses are not seen. Read it with
``python tests/_compile_log.py DIR`` (a table by file). Off by default: nothing is registered.
"""

import json
import os
import sys
import time
from collections import defaultdict
from pathlib import Path

EVENTS = {
    "/jax/core/compile/jaxpr_trace_duration": "trace_s",
    "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower_s",
    "/jax/core/compile/backend_compile_duration": "compile_s",
}


class CompileLog:
    def __init__(self, folder):
        self.folder = Path(folder)
        self.current = None
        self.t0 = 0.0
        self.rows = defaultdict(lambda: defaultdict(float))
        self.big = defaultdict(list)

    def duration(self, event, secs, fun_name=None, **_):
        key = EVENTS.get(event)
        if key is not None and self.current is not None:
            row = self.rows[self.current]
            row[key] += secs
            if key == "compile_s":
                row["compiles"] += 1
                if secs >= 1.0:
                    self.big[self.current].append([str(fun_name), round(secs, 2)])

    def event(self, event, **_):
        if event == "/jax/compilation_cache/cache_hits" and self.current is not None:
            self.rows[self.current]["cache_hits"] += 1

    def start(self, nodeid):
        self.current = nodeid
        self.t0 = time.perf_counter()

    def stop(self):
        if self.current is not None:
            self.rows[self.current]["wall_s"] += time.perf_counter() - self.t0
        self.current = None

    def write(self, worker):
        self.folder.mkdir(parents=True, exist_ok=True)
        (self.folder / f"{worker}-{os.getpid()}.json").write_text(
            json.dumps(
                {k: {**v, "big": self.big.get(k, [])} for k, v in self.rows.items()}, indent=1
            )
        )


def register():
    """The recorder, registered with jax.monitoring, or None when the variable is unset."""
    folder = os.environ.get("HAFC_TEST_COMPILE_LOG")
    if not folder:
        return None
    import jax.monitoring

    log = CompileLog(folder)
    jax.monitoring.register_event_duration_secs_listener(log.duration)
    jax.monitoring.register_event_listener(log.event)
    return log


def table(folder):
    by_file = defaultdict(lambda: defaultdict(float))
    for path in Path(folder).glob("*.json"):
        for nodeid, row in json.loads(path.read_text()).items():
            f = by_file[nodeid.split("::")[0]]
            for k, v in row.items():
                if k != "big":
                    f[k] += v
            f["tests"] += 1
    keys = ["tests", "wall_s", "trace_s", "lower_s", "compile_s", "compiles", "cache_hits"]
    print(f"{'file':44s}" + "".join(f"{k:>11s}" for k in keys))
    total = defaultdict(float)
    for name, f in sorted(by_file.items(), key=lambda kv: -kv[1]["wall_s"]):
        print(f"{name:44s}" + "".join(f"{f[k]:11.1f}" for k in keys))
        for k in keys:
            total[k] += f[k]
    print(f"{'all':44s}" + "".join(f"{total[k]:11.1f}" for k in keys))


if __name__ == "__main__":
    table(sys.argv[1])
