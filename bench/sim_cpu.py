#!/usr/bin/env python3
"""CPU time of `coop sim` runs, interleaved between builds (BENCHMARKS.md, "Simulator speed").

    python3 bench/sim_cpu.py [--runs 10] SCENARIO COOP_BIN [COOP_BIN ...] [-- SIM ARGS ...]

Runs `COOP_BIN sim SCENARIO [SIM ARGS]` RUNS times for each binary, alternating
(A B A B ...), so that a busy machine slows every build alike, and prints per binary the
median and best CPU time of a whole process (user + sys from wait4, which counts no time
spent waiting for a core) with the real-time factor (simulated horizon / CPU time) and,
from the second binary on, the ratio of medians against the first (the baseline). The
horizon is read from each run's `--summary-json`. Python standard library only.

A baseline binary from another commit: `git worktree add /tmp/base REV && cargo build
--release -p cli --manifest-path /tmp/base/Cargo.toml` (then /tmp/base/target/release/coop).
"""

import argparse
import json
import os
import statistics
import sys
import tempfile


def run_once(binary, scenario, extra, summary):
    pid = os.fork()
    if pid == 0:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 1)
        os.dup2(null, 2)
        try:
            os.execv(binary, [binary, "sim", scenario, "--summary-json", summary] + extra)
        finally:
            os._exit(127)
    _, status, usage = os.wait4(pid, 0)
    if status != 0:
        raise RuntimeError(f"{binary} sim {scenario} failed (wait status {status})")
    with open(summary) as f:
        horizon = json.load(f)["duration_s"]
    return (usage.ru_utime + usage.ru_stime) * 1e3, horizon


def main():
    argv = sys.argv[1:]
    extra = []
    if "--" in argv:
        i = argv.index("--")
        argv, extra = argv[:i], argv[i + 1:]
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=10)
    p.add_argument("scenario")
    p.add_argument("bins", nargs="+", metavar="COOP_BIN")
    args = p.parse_args(argv)
    if args.runs < 1:
        p.error("--runs must be at least 1")
    times = {b: [] for b in args.bins}
    horizon = None
    with tempfile.TemporaryDirectory() as tmp:
        summary = os.path.join(tmp, "summary.json")
        for _ in range(args.runs):
            for b in args.bins:
                ms, horizon = run_once(b, args.scenario, extra, summary)
                times[b].append(ms)
    base = statistics.median(times[args.bins[0]])
    print(f"{args.scenario} {' '.join(extra)}: {horizon:g} s simulated, {args.runs} runs "
          f"per binary, interleaved; CPU time per run")
    for b in args.bins:
        med, best = statistics.median(times[b]), min(times[b])
        ratio = "" if b == args.bins[0] else f", median {med / base:.3f}x the first"
        print(f"  {b}: median {med:.1f} ms ({horizon * 1e3 / med:.0f}x real time), "
              f"best {best:.1f} ms ({horizon * 1e3 / best:.0f}x){ratio}")


if __name__ == "__main__":
    try:
        main()
    except RuntimeError as e:
        print(f"bench/sim_cpu.py: {e}", file=sys.stderr)
        sys.exit(1)
