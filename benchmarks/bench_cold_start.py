"""The newcomer's first run: wall time of the README's main command on a cold and a warm
kernel cache.

    python benchmarks/bench_cold_start.py [--rounds 5] [--config configs/paper_full.yaml]

Each round runs ``flatforce run CONFIG`` (PNG included, as the README's command does) twice in a
fresh process: first with an empty numba cache (a fresh ``NUMBA_CACHE_DIR``: every kernel
compiled, the warm-up process on the second core included), then again on the cache the first
run left (kernels loaded).  Rounds alternate, so a slow minute of the machine hits both.  The
numba compile events of the cold run give the compile time per kernel and process
(``--kernels``).  Prints the medians, the spread and one line per round; writes nothing else.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_TRACE = r'''
import atexit, os, time
from numba.core import event
_log, _depth = open(os.environ["FLATFORCE_BENCH_TRACE"], "a"), [0]
class _L(event.Listener):
    def on_start(self, e):
        if _depth[0] == 0:
            self.t = time.time()
        _depth[0] += 1
    def on_end(self, e):
        _depth[0] -= 1
        if _depth[0] == 0:
            _log.write(f"{os.getpid()} {self.t:.3f} {time.time() - self.t:.3f} {e.data['dispatcher'].py_func.__qualname__}\n")
            _log.flush()
event.register("numba:compile", _L())
'''


def run(config: str, cache: str, trace: str | None, out: str) -> float:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    if trace:  # numba's compile events, recorded by a sitecustomize in both processes
        site = Path(cache) / "site"
        site.mkdir(exist_ok=True)
        (site / "sitecustomize.py").write_text(_TRACE)
        env.update(PYTHONPATH=str(site), FLATFORCE_BENCH_TRACE=trace)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "flatforce", "run", config, "-q", "-o", out], cwd=ROOT, env=env,
                   check=True, stdout=subprocess.DEVNULL)  # fmt: skip
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--config", default="configs/paper_full.yaml")
    ap.add_argument("--kernels", action="store_true", help="print the cold run's compile time per kernel")
    args = ap.parse_args()
    cold, warm = [], []
    for k in range(args.rounds):
        with tempfile.TemporaryDirectory() as tmp:
            trace = str(Path(tmp) / "trace.txt") if args.kernels and k == 0 else None
            cold.append(run(args.config, tmp, trace, str(Path(tmp) / "out")))
            warm.append(run(args.config, tmp, None, str(Path(tmp) / "out")))
            print(f"round {k + 1}: cold {cold[-1]:.2f} s, warm {warm[-1]:.2f} s", flush=True)
            if trace:
                rows = [line.split() for line in Path(trace).read_text().splitlines()]
                t0 = min(float(r[1]) for r in rows)
                pids = sorted({r[0] for r in rows}, key=lambda p: min(float(r[1]) for r in rows if r[0] == p))
                for r in sorted(rows, key=lambda r: float(r[1])):
                    who = "run " if r[0] == pids[0] else "warm"
                    print(f"  {who} {float(r[1]) - t0:6.2f} s +{float(r[2]):5.2f} s  {r[3]}")
                for p in pids:
                    print(f"  {'run ' if p == pids[0] else 'warm'} compiles {sum(float(r[2]) for r in rows if r[0] == p):.2f} s")
    for name, xs in (("cold", cold), ("warm", warm)):
        print(f"{name}: median {statistics.median(xs):.2f} s, min {min(xs):.2f}, max {max(xs):.2f} "
              f"({len(xs)} runs, {args.config})")  # fmt: skip


if __name__ == "__main__":
    main()
