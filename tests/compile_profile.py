"""Where the suite's time goes: JAX's tracing, lowering and XLA compile time, per test and program.

The suite is compile-bound (README, "Layout of the code"); this opt-in pytest plugin records JAX's
compile events (``jax.monitoring``) per test in every xdist worker, and its ``main`` sums them:

    PYTHONPATH=tests DTL_JAX_COMPILE_PROFILE=/tmp/cprof pytest -p compile_profile
    python tests/compile_profile.py /tmp/cprof

Not a test module (no ``test_`` prefix): nothing here runs unless asked for with ``-p``.
"""

from __future__ import annotations

import collections
import glob
import json
import os
import sys

import pytest

ENV = "DTL_JAX_COMPILE_PROFILE"
_current = ["<collection>"]
_rows: list = []


def _listener(event: str, duration: float, **kw) -> None:
    # (compile_time_saved_sec is what a persistent-cache hit saved, not time spent)
    if (event.startswith("/jax/core/compile/") or "compilation_cache" in event) and not event.endswith("saved_sec"):
        _rows.append((_current[0], event.rsplit("/", 1)[-1], str(kw.get("fun_name", "")), duration))


def pytest_configure(config):
    import jax

    jax.monitoring.register_event_duration_secs_listener(_listener)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    _current[0] = item.nodeid
    yield
    _current[0] = "<between tests>"


def pytest_sessionfinish(session):
    folder = os.environ.get(ENV)
    if folder:
        os.makedirs(folder, exist_ok=True)
        with open(os.path.join(folder, f"{os.getpid()}.json"), "w") as f:
            json.dump(_rows, f)


def main(folder: str, top: int = 30) -> None:
    """Print the compile seconds by program (trace, lower, compile) and by test."""
    rows = [r for path in glob.glob(os.path.join(folder, "*.json")) for r in json.load(open(path))]
    by_fun: dict = collections.defaultdict(collections.Counter)
    by_test: collections.Counter = collections.Counter()
    for test, event, fun, seconds in rows:
        by_fun[fun.removeprefix("jit(").removesuffix(")")][event] += seconds
        by_test[test] += seconds
    print(f"{sum(by_test.values()):.0f} s of compile events in {len(rows)} events\n\nby program:")
    for fun, ev in sorted(by_fun.items(), key=lambda kv: -sum(kv[1].values()))[:top]:
        print(f"{sum(ev.values()):8.1f} s  {fun or '?':40s} " + "  ".join(f"{k.removesuffix('_duration')}={v:.0f}" for k, v in ev.most_common()))
    print("\nby test:")
    for test, s in by_test.most_common(top):
        print(f"{s:8.1f} s  {test}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else os.environ.get(ENV, "/tmp/cprof"))
