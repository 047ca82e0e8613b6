"""Shared helpers of the bench scripts: hardware and commit strings, timing, result files.

Every bench writes ``bench/results/<name>.json`` as
``{"command", "commit", "date", "hardware", "figures"}``. Figures measured on different machines
(``gpu.*`` on the device's GPU, ``cpu.*`` on a 2-core machine) are merged into one file, so
``command``, ``commit``, ``date`` and ``hardware`` are mappings keyed by the platform prefix.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS_DIR = ROOT / "bench" / "results"


def hardware(backend: str) -> str:
    if backend == "gpu":
        import jax
        return f"{jax.devices()[0].device_kind} x{jax.device_count()}"
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores"


def commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True,
                             text=True, timeout=10)
        return out.stdout.strip() if out.returncode == 0 and out.stdout.strip() else "uncommitted"
    except (OSError, subprocess.SubprocessError):
        return "uncommitted"


def median_time(fn, *args, repeats: int = 5) -> float:
    """Median wall time of ``fn(*args)`` (results blocked on), after one untimed warm-up call."""
    import jax
    import numpy as np
    jax.block_until_ready(fn(*args))
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def write_results(name: str, prefix: str, figures: dict, backend: str) -> Path:
    """Merge ``figures`` into bench/results/<name>.json (atomic write); ``prefix`` is the
    platform key ("cpu", "gpu", ...) under which command/commit/date/hardware are recorded."""
    out = RESULTS_DIR / f"{name}.json"
    data = {}
    if out.is_file():
        try:
            data = json.loads(out.read_text())
        except json.JSONDecodeError:
            data = {}

    def keyed(field, value):
        old = data.get(field)
        old = old if isinstance(old, dict) else {}
        return {**old, prefix: value}

    data["command"] = keyed("command", " ".join(["python", *sys.argv]).strip())
    data["commit"] = keyed("commit", commit())
    data["date"] = keyed("date", datetime.datetime.now(datetime.timezone.utc)
                         .isoformat(timespec="seconds"))
    data["hardware"] = keyed("hardware", hardware(backend))
    data["figures"] = {**data.get("figures", {}), **figures}
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    os.replace(tmp, out)
    return out
