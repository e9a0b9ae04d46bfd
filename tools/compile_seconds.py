"""A pytest plugin: each test's JAX compile, lowering and trace seconds (jax.monitoring's
duration events), its wall time and the persistent-cache entries it wrote (key, module, compile
seconds), one JSON file a worker, then the slowest tests and the programs that more than one
worker compiled printed by `python tools/compile_seconds.py DIR`. Where the suite's time goes is
mostly compiles.

  PYTHONPATH=tools COMPILE_SECONDS_DIR=DIR .venv/bin/python -m pytest -q -p compile_seconds
  .venv/bin/python tools/compile_seconds.py DIR [--top 30]
"""

import argparse
import collections
import json
import os
import sys
import time
from pathlib import Path

EVENTS = {"/jax/core/compile/backend_compile_duration": "compile_s",
          "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower_s",
          "/jax/core/compile/jaxpr_trace_duration": "trace_s"}
_current: dict = {"test": None}
_seconds: dict = collections.defaultdict(lambda: collections.defaultdict(float))


def _listener(event, duration, **_):
    if event in EVENTS and _current["test"] is not None:
        _seconds[_current["test"]][EVENTS[event]] += duration


def _recording(put):
    def put_and_record(cache_key, module_name, executable, backend, compile_time):
        if _current["test"] is not None:
            _seconds[_current["test"]].setdefault("writes", []).append([cache_key, module_name, compile_time])
        return put(cache_key, module_name, executable, backend, compile_time)

    return put_and_record


def pytest_configure(config):
    import jax.monitoring
    from jax._src import compilation_cache

    jax.monitoring.register_event_duration_secs_listener(_listener)
    compilation_cache.put_executable_and_time = _recording(compilation_cache.put_executable_and_time)


def pytest_runtest_protocol(item, nextitem):
    _current["test"] = item.nodeid
    _seconds[item.nodeid]["start_wall"] = time.time()


def pytest_runtest_logfinish(nodeid, location):
    row = _seconds.get(nodeid)
    if row is None or "start_wall" not in row:  # xdist's controller: the test ran on a worker
        return
    row["wall_s"] = time.time() - row.pop("start_wall")
    _current["test"] = None


def pytest_sessionfinish(session):
    if not _seconds:
        return
    folder = Path(os.environ.get("COMPILE_SECONDS_DIR", "compile_seconds"))
    folder.mkdir(parents=True, exist_ok=True)
    worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
    (folder / f"{worker}.json").write_text(json.dumps({k: dict(v) for k, v in _seconds.items()}, indent=1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir")
    ap.add_argument("--top", type=int, default=30)
    args = ap.parse_args()
    rows = {}
    for f in sorted(Path(args.dir).glob("*.json")):
        rows.update(json.loads(f.read_text()))
    if not rows:
        print(f"{args.dir}: no per-worker JSON files (run pytest with -p compile_seconds first)", file=sys.stderr)
        sys.exit(2)
    total = collections.Counter()
    writers = collections.defaultdict(list)  # cache key: (test, module, compile s) of every write
    for name, r in rows.items():
        for key, module, secs in r.pop("writes", []):
            writers[key].append((name, module, secs))
        total.update(r)
    print("  ".join(f"{k} {v:.0f}" for k, v in sorted(total.items())), f"({len(rows)} tests)")
    jax_s = lambda r: r.get("compile_s", 0) + r.get("lower_s", 0) + r.get("trace_s", 0)  # noqa: E731
    print(f"{'jax s':>7} {'wall s':>7}  test")
    for name, r in sorted(rows.items(), key=lambda kv: -jax_s(kv[1]))[:args.top]:
        print(f"{jax_s(r):7.1f} {r.get('wall_s', 0):7.1f}  {name}")
    again = {k: w for k, w in writers.items() if len(w) > 1}
    wasted = sum(secs for w in again.values() for _, _, secs in w[1:])
    print(f"\n{len(writers)} programs written to the persistent cache; {len(again)} of them compiled more than "
          f"once (by workers at the same time, or after a miss): about {wasted:.0f} s of compiles again")
    for w in sorted(again.values(), key=lambda w: -sum(s for _, _, s in w[1:])):
        tests = "; ".join(sorted({t for t, _, _ in w}))
        print(f"  {w[0][1]} ({len(w)} times, {w[0][2]} s each, whole seconds): {tests}")


if __name__ == "__main__":
    main()
