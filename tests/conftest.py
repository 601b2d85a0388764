"""Test configuration: float64 everywhere (the caller's choice, made here), fast CPU compilation."""

import os

# MJX on CPU compiles and runs far faster without the fusion emitters; set before JAX starts.
# The suite is compile-bound: LLVM's -O0 cuts its compile time by about a sixth (same semantics,
# no fast-math either way). Test-only: the library and the CLI leave LLVM at its default.
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_use_fusion_emitters=false --xla_backend_optimization_level=0")

# dtl_jax's program cache stays off (the CLI would turn it on): every test compiles what it runs,
# as CI does from an empty cache; tests/test_cache.py turns it on in its own folders.
os.environ["DTL_JAX_CACHE_DIR"] = "off"

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
# The suite is compile-bound and its pytest-xdist workers compile many of the same functions: a
# persistent compilation cache shared by the workers (test-only; the library sets nothing).
jax.config.update("jax_compilation_cache_dir", os.path.join(os.path.dirname(__file__), "..", ".pytest_cache", "jax"))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 2.0)

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

import dtl_jax  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
LAYOUTS = ROOT / "layouts"


@pytest.fixture(scope="session")
def paper_layout() -> dtl_jax.Layout:
    return dtl_jax.load_layout(LAYOUTS / "paper_2link.toml")
