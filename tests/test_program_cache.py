"""The on-disk traced programs of :mod:`mjx_graspadmm.program_cache` (a toy function; the
refinement's own program goes through it in every ADMM test): a second DiskProgram, as in a new
process, loads the program without tracing it and returns the same bits; another closed-over
value or argument shape is another entry; an unreadable entry warns and is traced again."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_graspadmm.program_cache import PROGRAMS_SUBDIR, DiskProgram


@pytest.fixture
def cache_dir(tmp_path):
    old = jax.config.jax_compilation_cache_dir
    jax.config.update("jax_compilation_cache_dir", str(tmp_path))
    yield tmp_path / PROGRAMS_SUBDIR
    jax.config.update("jax_compilation_cache_dir", old)


def _program(traces: list, scale: float):
    def f(tree, x):
        traces.append(1)   # runs only while tracing
        return {"y": jnp.sin(tree["a"] * scale) @ x, "n": tree["b"].sum()}
    return DiskProgram(jax.jit(f), "toy", ("toy", scale))


def test_second_program_loads_without_tracing_and_gives_the_same_bits(cache_dir):
    tree = {"a": jnp.linspace(0.0, 1.0, 12).reshape(3, 4), "b": jnp.arange(5)}
    x = jnp.ones((4, 2))
    first_traces, second_traces = [], []
    first = _program(first_traces, 2.0)(tree, x)
    assert len(first_traces) == 1 and len(list(cache_dir.glob("toy-*.pkl"))) == 1
    second = _program(second_traces, 2.0)(tree, x)
    assert second_traces == []                      # loaded, not traced
    for k in first:
        assert np.array_equal(np.asarray(first[k]), np.asarray(second[k]))
    # another closed-over value or argument shape: another entry (3 in all)
    _program([], 3.0)(tree, x)
    _program([], 2.0)(tree, jnp.ones((4, 3)))
    assert len(list(cache_dir.glob("toy-*.pkl"))) == 3


def test_unreadable_entry_warns_and_is_traced_again(cache_dir):
    tree = {"a": jnp.ones((3, 4)), "b": jnp.arange(5)}
    x = jnp.ones((4, 2))
    ref = _program([], 2.0)(tree, x)
    (entry,) = cache_dir.glob("toy-*.pkl")
    entry.write_bytes(entry.read_bytes()[:100])     # truncated
    traces = []
    with pytest.warns(UserWarning, match="could not be loaded"):
        out = _program(traces, 2.0)(tree, x)
    assert len(traces) == 1 and np.array_equal(np.asarray(out["y"]), np.asarray(ref["y"]))


def test_without_a_cache_folder_it_is_plain_jit(cache_dir):
    jax.config.update("jax_compilation_cache_dir", "")
    traces = []
    prog = _program(traces, 2.0)
    prog({"a": jnp.ones((3, 4)), "b": jnp.arange(5)}, jnp.ones((4, 2)))
    assert len(traces) == 1 and prog._cache_size() == 1 and not cache_dir.exists()


def test_a_program_export_refuses_runs_as_jit(cache_dir):
    """A host callback cannot be exported: the program warns once and runs as plain jit."""
    def f(x):
        return jax.pure_callback(np.sin, jax.ShapeDtypeStruct(x.shape, x.dtype), x) + 1.0
    prog = DiskProgram(jax.jit(f), "callback", ("callback",))
    x = jnp.linspace(0.0, 1.0, 4)
    with pytest.warns(UserWarning, match="not exportable"):
        out = prog(x)
    np.testing.assert_allclose(np.asarray(out), np.sin(np.asarray(x)) + 1.0, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(prog(x)), np.asarray(out))   # no second warning needed
    assert not list(cache_dir.glob("callback-*.pkl"))
