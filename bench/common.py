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
# The paper's type-unaware Allegro setting uses Dexonomy's fingertip templates, which are all
# 4-fingertip grasps (index, middle, ring, thumb), so the quality benches run our 4-finger
# fingertip templates. With our 2- and 3-finger ones too ("fingertip"), the pinches took most
# attempts, and the 4-object CPU subset measured GSR 53.6 % against 60.4 % with these.
PAPER_TEMPLATES = "fingertip_4"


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
    """HEAD's commit; in a tree unpacked from ``git archive`` (the device benches, see
    bench/device/run_head.sh) the commit that archive wrote into COMMIT; else "uncommitted"."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True,
                             text=True, timeout=10)
        if out.returncode == 0 and out.stdout.strip():
            return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    stamp = ROOT / "COMMIT"
    return stamp.read_text().strip() if stamp.is_file() else "uncommitted"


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


def read_results(name: str) -> dict:
    """bench/results/<name>.json as written by :func:`write_results` (command, commit, date,
    hardware, figures)."""
    return json.loads((RESULTS_DIR / f"{name}.json").read_text())


def write_results(name: str, prefix: str, figures: dict, backend: str,
                  measured_on: str | None = None) -> Path:
    """Merge ``figures`` into bench/results/<name>.json (atomic write); ``prefix`` is the
    platform key ("cpu", "gpu", ...) under which command/commit/date/hardware are recorded
    (``measured_on``: the hardware of figures measured elsewhere, e.g. merged split runs)."""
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
    data["hardware"] = keyed("hardware", measured_on or hardware(backend))
    data["figures"] = {**data.get("figures", {}), **figures}
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    os.replace(tmp, out)
    return out


def mug_case(cfg, hand=None):
    """The refinement benchmarks' shared input: ``hand`` (default the built-in Allegro) with
    its fingertip templates, the built-in mug at 0.1 m and its surface samples
    (``cfg.init.surface_points``, seed 0). Returns a namespace
    with hand, templates, frames, obj (ScaledObject), sp, sn, tensors, com and
    ``initialise(key)`` -> Candidates with hand points (not jitted; jit it to time it)."""
    from types import SimpleNamespace

    import jax.numpy as jnp

    from mjx_graspadmm import init
    from mjx_graspadmm.assets.hands import load_hand
    from mjx_graspadmm.assets.procedural import builtin_object
    from mjx_graspadmm.assets.templates import load_templates, stack_templates

    hand = hand or load_hand("allegro_right")
    templates = stack_templates(load_templates(hand, names=["fingertip"]), hand)
    frames = init.template_frames(hand, templates)
    obj = builtin_object("mug", cfg.objects).scaled(0.1)
    sp, sn = init.sample_surface(*obj.surface(), cfg.init.surface_points, 0)
    tensors = obj.tensors.to_jax()
    com = jnp.asarray(obj.center_of_mass, jnp.float32)

    def initialise(key):
        return init.with_hand_points(init.initialise(tensors, frames, sp, sn, com, key,
                                                     cfg.init, cfg.quality), templates)
    return SimpleNamespace(hand=hand, templates=templates, frames=frames, obj=obj, sp=sp, sn=sn,
                           tensors=tensors, com=com, initialise=initialise)


def tile(cands, n: int):
    """``cands`` (a pytree with leading candidate axis) repeated to exactly ``n`` candidates."""
    import jax
    import numpy as np

    reps = -(-n // cands.root_pos.shape[0])
    return jax.tree_util.tree_map(lambda x: np.concatenate([np.asarray(x)] * reps)[:n], cands)
