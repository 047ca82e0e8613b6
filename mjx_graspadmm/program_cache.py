"""Traced programs kept on disk, so that a second run starts without tracing them again.

JAX's persistent compilation cache skips XLA's compile, but it is keyed by the lowered program,
so every new process still traces and lowers the refinement first. Measured on 2 CPU cores (AMD
EPYC), 16 candidates, with another job running: 8.6 s tracing, 2.0 s lowering and 5.1 s loading
the cached executable, before the first refined batch.

:class:`DiskProgram` wraps a jitted function. It saves the function's traced program as a
``jax.export`` artifact (StableHLO, taking and returning flat tuples of arrays). A later process
deserialises it instead of tracing. The executable itself still comes from JAX's own cache,
because every process, the first included, runs the exported program. An earlier attempt
serialised the executable instead (``jax.experimental.serialize_executable``). It was not
safe on CPU: loaded executables crashed unless jaxlib's LAPACK kernels were registered, and
executables that had come from JAX's cache serialised into entries that would not run.

An entry is keyed by everything that decides the program without tracing it:

* ``static``: the values the function closes over (the config, the hand's constant tables,
  the scan length), by ``repr`` (frozen dataclasses and tuples: complete and deterministic);
* the call's pytree structure, by value (it holds ``mjx.Model``'s static fields), and every
  leaf's shape, dtype and weak type;
* the source of every module of this package, the jax, jaxlib and MuJoCo versions,
  ``XLA_FLAGS``, the backend and the device kind.

Entries live in ``<jax_compilation_cache_dir>/mjx_graspadmm_programs``. The function runs as
plain ``jax.jit`` when no cache folder is configured, when the call's inputs are spread over
several devices (sharded candidates), or when ``jax.export`` refuses the program (reported with
a warning). An entry that cannot be read is reported with a warning and traced again.
"""

from __future__ import annotations

import functools
import hashlib
import os
import pickle
import warnings
from pathlib import Path

import jax

PROGRAMS_SUBDIR = "mjx_graspadmm_programs"


@functools.lru_cache(maxsize=1)
def _build_digest() -> str:
    """Digest of this package's sources and the versions the programs depend on."""
    import jaxlib
    import mujoco

    h = hashlib.sha256()
    for path in sorted(Path(__file__).resolve().parent.rglob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    h.update(f"{jax.__version__} {jaxlib.__version__} {mujoco.__version__}".encode())
    h.update(os.environ.get("XLA_FLAGS", "").encode())
    return h.hexdigest()


def _on_several_devices(leaves) -> bool:
    return any(len(getattr(getattr(x, "sharding", None), "device_set", ())) > 1 for x in leaves)


class DiskProgram:
    """``fn`` (a ``jax.jit`` function) whose traced program persists across processes.

    ``name`` names the files; ``static`` is what ``fn`` closes over (see the module docstring).
    Calling it is calling ``fn``. ``_cache_size()`` counts the programs this object has traced
    or loaded (one per distinct argument signature).
    """

    def __init__(self, fn, name: str, static):
        self.fn, self.name = fn, name
        self._static = repr(static)
        self._programs: dict = {}

    def _cache_size(self) -> int:
        return len(self._programs) + self.fn._cache_size()

    def __call__(self, *args):
        leaves, treedef = jax.tree_util.tree_flatten(args)
        folder = jax.config.jax_compilation_cache_dir
        if not folder or _on_several_devices(leaves):
            return self.fn(*args)
        signature = (treedef, tuple(str(jax.typeof(x)) for x in leaves))
        program = self._programs.get(signature)
        if program is None:
            program = self._load_or_export(Path(folder) / PROGRAMS_SUBDIR, signature, args)
            self._programs[signature] = program
        call, out_tree = program
        if call is None:  # not exportable: plain jit
            return self.fn(*args)
        return jax.tree_util.tree_unflatten(out_tree, call(*leaves))

    def _path(self, folder: Path, signature) -> Path:
        h = hashlib.sha256()
        treedef, avals = signature
        # The structure by value: its text shows static numpy fields by object address.
        for part in (_build_digest(), self._static, pickle.dumps(treedef), repr(avals),
                     jax.default_backend(), jax.devices()[0].device_kind):
            h.update(part if isinstance(part, bytes) else part.encode())
            h.update(b"\0")
        return folder / f"{self.name}-{h.hexdigest()[:40]}.pkl"

    def _load_or_export(self, folder: Path, signature, args):
        """(jitted call of the exported program on the flat leaves, output tree); (None,
        None) when ``jax.export`` refuses the program."""
        from jax import export

        path = self._path(folder, signature)
        if path.is_file():
            try:
                blob, out_tree = pickle.loads(path.read_bytes())
                return jax.jit(export.deserialize(blob).call), out_tree
            except Exception as e:  # noqa: BLE001 - an unreadable entry is traced again
                warnings.warn(f"traced program {path} could not be loaded ({e!r}); "
                              f"tracing it again", stacklevel=3)
        treedef = signature[0]
        out_tree = []

        def flat(*leaves):
            out, tree = jax.tree_util.tree_flatten(self.fn(*jax.tree_util.tree_unflatten(
                treedef, leaves)))
            out_tree.append(tree)
            return tuple(out)

        try:
            exported = export.export(jax.jit(flat))(*jax.tree_util.tree_leaves(args))
        except Exception as e:  # noqa: BLE001 - e.g. a custom call jax.export does not take
            warnings.warn(f"{self.name}: program not exportable ({e!r}); it runs as jax.jit "
                          f"and is traced in every process", stacklevel=3)
            return None, None
        try:
            folder.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
            tmp.write_bytes(pickle.dumps((exported.serialize(), out_tree[0])))
            os.replace(tmp, path)
        except Exception as e:  # noqa: BLE001 - a program that cannot be kept still runs
            warnings.warn(f"traced program not saved to {path} ({e!r})", stacklevel=3)
        return jax.jit(exported.call), out_tree[0]


__all__ = ["PROGRAMS_SUBDIR", "DiskProgram"]
