#!/usr/bin/env python3
"""Runtime and recording benchmarks of the real processes (issues 3 and 4).

Runs `coop launch` / `leader` / `agent` from the release build, reads each process's
`<out>/<role>-<node>.report.json` and samples each process's CPU time from
/proc/<pid>/stat (utime + stime, all threads) during the steady part of the run, and
prints tables. Python standard library only. Normally started by `bench/runtime.sh`,
which builds the binaries first.

    python3 bench/runtime.py [--only loop,scaling,latency,recording]
        [--loop-seconds 60] [--scaling-seconds 20] [--record-seconds 30]
        [--scaling-nodes 5,20,50] [--bin-dir target/release] [--work DIR]

Sections:
  loop       ch5_manipulators (leader + 5 agents) at 1 kHz: default (SCHED_FIFO 80,
             sleep_then_spin:50000), --rt-priority=0, --sleep=naive; then the
             loop_timing example (synthetic step, one process) for the same policies.
  scaling    consensus_integrators (its native 100 Hz) on a chain digraph (node k hears
             k-1, the leader pins node 1) with 5, 20, 50 agents: CPU per agent, overruns.
  latency    the zenoh_latency example (raw Zenoh vs the coop state path), verbatim.
  recording  `cargo bench -p coop-bench --bench record` (writer throughput), then ch5 at 1 kHz
             run directly (leader --listen, agents --connect) without and with --out:
             the CPU per agent that recording adds.

CPU figures are percent of one core, averaged over a window that starts 2 s after the
run's start and ends 1 s before the first agent exits. "other load" is the machine's busy
CPU time in that window minus the benchmark's own processes: work by anything else on
the machine (compilers, other tests), in percent of one core.
"""

import argparse
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time

CLK_TCK = os.sysconf("SC_CLK_TCK")
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CH5 = os.path.join(ROOT, "scenarios", "ch5_manipulators.toml")
CONSENSUS = os.path.join(ROOT, "scenarios", "consensus_integrators.toml")
# Window margins, s: after the scenario start (start-up, liveliness, first ticks) and
# before the first agent exits (shutdown).
WINDOW_LEAD_S = 2.0
WINDOW_TAIL_S = 1.0
SAMPLE_PERIOD_S = 0.25


def us(ns):
    """ns -> µs string with one decimal."""
    return f"{ns / 1000.0:.1f}"


def machine_busy_ticks():
    """(busy, total) jiffies summed over all CPUs from /proc/stat."""
    with open("/proc/stat") as f:
        fields = [int(x) for x in f.readline().split()[1:]]
    idle = fields[3] + fields[4]  # idle + iowait
    total = sum(fields[:8])  # guest time is already inside user/nice
    return total - idle, total


def proc_stat(pid):
    """(comm, ppid, utime+stime jiffies) of a pid, or None if it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            s = f.read()
    except OSError:
        return None
    comm = s[s.index("(") + 1 : s.rindex(")")]
    rest = s[s.rindex(")") + 2 :].split()
    # rest[0] is field 3 (state); utime, stime are fields 14, 15.
    return comm, int(rest[1]), int(rest[11]) + int(rest[12])


def proc_label(pid, comm):
    """`leader`, `agent-<i>` from the command line, or None for other processes."""
    if comm not in ("agent", "leader"):
        return None
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            argv = f.read().split(b"\0")
    except OSError:
        return None
    if comm == "leader":
        return "leader"
    for i, a in enumerate(argv):
        if a == b"--node" and i + 1 < len(argv):
            return f"agent-{argv[i + 1].decode()}"
    return None


class CpuSampler:
    """Samples the CPU time of the `agent`/`leader` processes whose parent is one of
    `parents` (the launcher, or this script), every SAMPLE_PERIOD_S, in a thread."""

    def __init__(self, parents):
        self.parents = set(parents)
        self.samples = []  # (t, machine_busy, {label: (pid, jiffies)}, own_jiffies)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self):
        self._thread.start()
        return self

    def stop(self):
        self._stop.set()
        self._thread.join()

    def _scan(self):
        procs = {}
        own = 0
        for name in os.listdir("/proc"):
            if not name.isdigit():
                continue
            st = proc_stat(int(name))
            if st is None:
                continue
            comm, ppid, jiffies = st
            if int(name) in self.parents or int(name) == os.getpid():
                own += jiffies
            if ppid not in self.parents:
                continue
            label = proc_label(int(name), comm)
            if label is not None:
                procs[label] = (int(name), jiffies)
        return procs, own

    def _run(self):
        while not self._stop.is_set():
            t = time.monotonic()
            busy, _ = machine_busy_ticks()
            procs, own = self._scan()
            self.samples.append((t, busy, procs, own))
            self._stop.wait(SAMPLE_PERIOD_S)

    def cpu(self, run_s):
        """Per-label CPU in % of one core over the steady window, and the other load.

        The window ends WINDOW_TAIL_S before the first agent exits and starts
        run_s - WINDOW_LEAD_S before that end, i.e. WINDOW_LEAD_S after the common start."""
        last_seen = {}
        for t, _, procs, _ in self.samples:
            for label in procs:
                last_seen[label] = t
        agents = [t for label, t in last_seen.items() if label.startswith("agent")]
        if not agents:
            raise RuntimeError("no agent process was seen")
        end = min(agents) - WINDOW_TAIL_S
        begin = end - run_s + WINDOW_LEAD_S + WINDOW_TAIL_S
        inside = [s for s in self.samples if begin <= s[0] <= end]
        if len(inside) < 2:
            raise RuntimeError(f"CPU window too short ({len(inside)} samples)")
        a, b = inside[0], inside[-1]
        dt = b[0] - a[0]
        out = {}
        ours = 0
        for label, (pid, j1) in b[2].items():
            if label in a[2] and a[2][label][0] == pid:
                d = j1 - a[2][label][1]
                out[label] = 100.0 * d / CLK_TCK / dt
                ours += d
        ours += b[3] - a[3]
        other = 100.0 * ((b[1] - a[1]) - ours) / CLK_TCK / dt
        return out, other, dt


def load_reports(out_dir):
    """{label: report dict} of the run directory."""
    reports = {}
    for name in sorted(os.listdir(out_dir)):
        m = re.fullmatch(r"(agent|leader)-(\d+)\.report\.json", name)
        if m:
            with open(os.path.join(out_dir, name)) as f:
                label = "leader" if m.group(1) == "leader" else f"agent-{m.group(2)}"
                reports[label] = json.load(f)
    return reports


def node_key(label):
    return -1 if label == "leader" else int(label.split("-")[1])


def loop_table(reports, cpu, naive=False):
    """Per-process loop figures from the reports, with a worst-agent row."""
    late = "drift" if naive else "late"
    head = (
        f"{'process':<9} {'ticks':>6} {'overr':>5} {'skip':>4} {late + ' p50':>10} "
        f"{late + ' p99':>10} {late + ' max':>10} {'step p50':>9} {'step p99':>9} "
        f"{'jit p99':>9} {'jit max':>9} {'cpu %':>6} {'steal ms':>8} {'st max/s':>8}"
    )
    lines = [head]
    rows = []
    for label in sorted(reports, key=node_key):
        ls = reports[label]["loop_stats"]
        row = (
            label,
            ls["ticks_run"],
            ls["overruns"],
            ls["skipped"],
            ls["lateness"]["p50_ns"],
            ls["lateness"]["p99_ns"],
            ls["lateness"]["max_ns"],
            ls["compute"]["p50_ns"],
            ls["compute"]["p99_ns"],
            ls["period_jitter"]["p99_ns"],
            ls["period_jitter"]["max_ns"],
            cpu.get(label, float("nan")),
            reports[label]["steal"]["total_ns"],
            reports[label]["steal"]["max_per_s_ns"],
        )
        rows.append(row)
    agents = [r for r in rows if r[0] != "leader"]
    if agents:
        worst = ("worst agt",) + tuple(
            (min if i == 0 else max)(r[i + 1] for r in agents) for i in range(13)
        )
        rows.append(worst)
    for r in rows:
        lines.append(
            f"{r[0]:<9} {r[1]:>6} {r[2]:>5} {r[3]:>4} {us(r[4]):>10} {us(r[5]):>10} "
            f"{us(r[6]):>10} {us(r[7]):>9} {us(r[8]):>9} {us(r[9]):>9} {us(r[10]):>9} "
            f"{r[11]:>6.1f} {r[12] / 1e6:>8.0f} {r[13] / 1e6:>8.0f}"
        )
    return "\n".join(lines)


def coop_launch(bins, scenario, out_dir, duration, sets=(), process_args=(), log=None,
                allow_failure=False):
    """Runs `coop launch` with CPU sampling; returns (reports, cpu, other, window_s, exit
    status). A failed launch raises unless `allow_failure`."""
    cmd = [os.path.join(bins, "coop"), "launch", scenario, "--duration", str(duration),
           "--out", out_dir]
    for s in sets:
        cmd += ["--set", s]
    for a in process_args:
        cmd.append(f"--process-arg={a}")
    print("$ " + " ".join(cmd), flush=True)
    with open(log, "w") as logf:
        proc = subprocess.Popen(cmd, stdout=logf, stderr=subprocess.STDOUT, cwd=ROOT)
        sampler = CpuSampler([proc.pid]).start()
        rc = proc.wait()
        sampler.stop()
    if rc != 0 and not allow_failure:
        raise RuntimeError(f"coop launch exited with {rc}; see {log}")
    cpu, other, window = sampler.cpu(duration)
    return load_reports(out_dir), cpu, other, window, rc


def loadavg():
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


class Load:
    """`n` busy processes at normal priority (a stand-in for other work on the machine,
    such as a compiler), running while the context is open."""

    def __init__(self, n):
        self.n = n
        self.procs = []

    def __enter__(self):
        for _ in range(self.n):
            self.procs.append(subprocess.Popen(
                [sys.executable, "-c", "while True: pass"]))
        return self

    def __exit__(self, *exc):
        for p in self.procs:
            p.kill()
            p.wait()


def section_loop(args, work):
    print("\n## Loop timing: ch5_manipulators, leader + 5 agents, 1 kHz\n")
    if args.load:
        print(f"(with {args.load} busy processes at normal priority as load)\n")
    with Load(args.load):
        loop_runs(args, work)


def loop_runs(args, work):
    configs = [
        ("default: SCHED_FIFO 80, sleep_then_spin:50000, cpu latency 0 us", [], False),
        ("--cpu-latency-us=off (idle CPUs may halt)", ["--cpu-latency-us=off"], False),
        ("--sleep=sleep (no spin), cpu latency 0 us", ["--sleep=sleep"], False),
        ("--sleep=sleep --cpu-latency-us=off", ["--sleep=sleep", "--cpu-latency-us=off"],
         False),
        ("--rt-priority=0 (no SCHED_FIFO; memory still locked)", ["--rt-priority=0"], False),
        ("--sleep=naive (thread::sleep(period), SCHED_FIFO 80)", ["--sleep=naive"], True),
    ]
    wanted = [w for w in args.loop_configs.split(",") if w]
    configs = [c for c in configs if not wanted or any(w in c[0] for w in wanted)]
    for title, pargs, naive in configs:
        out = os.path.join(work, "loop-" + ("_".join(a.strip("-").replace("=", "-")
                                                    for a in pargs) or "default"))
        before = loadavg()
        reports, cpu, other, window, _ = coop_launch(
            args.bin_dir, CH5, out, args.loop_seconds, process_args=pargs,
            log=out + ".log")
        print(f"\n### {title}\n")
        print(f"load average before: {before}; other load in the {window:.0f} s CPU window: "
              f"{other:.0f} % of one core; times in µs\n")
        print(loop_table(reports, cpu, naive))
        if naive:
            print("\n(naive: 'drift' = wake time minus the ideal grid, which grows without "
                  "bound; 'jit' = |measured period - 1 ms| is the comparable figure)")
        sys.stdout.flush()
    cmd = ["cargo", "run", "--release", "-q", "-p", "coop-bench", "--example", "loop_timing",
           "--", "--seconds", str(args.loop_timing_seconds), "--hz", "1000"]
    print("\n### loop_timing example (one process, synthetic 20 µs step)\n")
    print("$ " + " ".join(cmd), flush=True)
    subprocess.run(cmd, cwd=ROOT, check=True)


def chain_scenario(n, path):
    """consensus_integrators with `n` nodes on a chain digraph 0 -> 1 -> 2 -> ... -> n
    (node k hears k - 1, the leader pins node 1: a spanning tree rooted at the leader) and
    initial states spread over [-4, 4]."""
    with open(CONSENSUS) as f:
        text = f.read()
    edges = ",\n".join(f"  {{ from = {k - 1}, to = {k} }}" for k in range(2, n + 1))
    graph = f"[graph]\nnodes = {n}\nedges = [\n{edges}\n]\npins = [{{ node = 1 }}]\n\n"
    agents = "".join(f"[[agents]]\nnode = {k}\ninitial = [{(k % 9) - 4}.0]\n"
                     for k in range(1, n + 1))
    text, c1 = re.subn(r"(?ms)^\[graph\]\n.*?(?=^\[leader\])", graph, text)
    text, c2 = re.subn(r"(?ms)^# Spread-out initial states\.\n.*?(?=^\[controller\])",
                       agents + "\n", text)
    text, c3 = re.subn(r'(?m)^name = "consensus_integrators"', f'name = "chain_{n}"', text)
    if (c1, c2, c3) != (1, 1, 1):
        raise RuntimeError(f"{CONSENSUS}: layout changed ([graph], [[agents]] or name not "
                           "found where expected); update chain_scenario")
    with open(path, "w") as f:
        f.write(text)


def section_scaling(args, work):
    print("\n## Scaling: consensus_integrators on a chain digraph at 100 Hz\n")
    rows = []
    failures = []
    for n in args.scaling_nodes:
        scn = os.path.join(work, f"chain_{n}.toml")
        chain_scenario(n, scn)
        out = os.path.join(work, f"scaling-{n}")
        before = loadavg()
        reports, cpu, other, window, rc = coop_launch(
            args.bin_dir, scn, out, args.scaling_seconds,
            sets=["time.control_dt_s=0.01"], process_args=["--wait-timeout-s=40"],
            log=out + ".log", allow_failure=True)
        agents = {label: r for label, r in reports.items() if label != "leader"}
        if not agents:
            raise RuntimeError(f"no agent of the {n}-agent run wrote a report; see {out}.log")
        if len(agents) != n:
            missing = sorted(node_key(f"agent-{k}") for k in range(1, n + 1)
                             if f"agent-{k}" not in agents)
            with open(out + ".log") as f:
                log_text = f.read()
            no_start = len(re.findall(r"no start announcement|stopped by a signal before the "
                                      r"run started", log_text))
            failures.append(f"{n} agents: coop launch exit status {rc}; {len(missing)} agents "
                            f"never ran ({no_start} of them report no start announcement / "
                            f"stopped before the start): nodes {missing}; figures below are "
                            f"over the {len(agents)} agents that ran")
        # CPU only of the agents that ran (the others sat waiting for the start).
        agent_cpu = sorted(v for k, v in cpu.items() if k in agents)
        ls = [a["loop_stats"] for a in agents.values()]
        rows.append((
            f"{n}" if len(agents) == n else f"{n}*", before, other, window,
            sum(agent_cpu) / len(agent_cpu), agent_cpu[len(agent_cpu) // 2], max(agent_cpu),
            cpu.get("leader", float("nan")), sum(agent_cpu),
            sum(x["overruns"] for x in ls), sum(x["skipped"] for x in ls),
            min(x["ticks_run"] for x in ls),
            max(x["lateness"]["p99_ns"] for x in ls),
            max(x["lateness"]["max_ns"] for x in ls),
            reports.get("leader", {}).get("loop_stats", {}).get("overruns", -1),
        ))
        print(f"  {n} agents done (load average before {before})", flush=True)
    print(f"\nCPU in % of one core over the steady window; times in µs\n")
    print(f"{'agents':>6} {'cpu/agt mean':>12} {'median':>7} {'max':>6} {'leader':>7} "
          f"{'all agts':>8} {'overruns':>8} {'skipped':>7} {'min ticks':>9} "
          f"{'worst late p99':>14} {'worst late max':>14} {'ldr overr':>9} {'other load':>10} "
          f"{'window s':>8}")
    for r in rows:
        print(f"{r[0]:>6} {r[4]:>12.2f} {r[5]:>7.2f} {r[6]:>6.2f} {r[7]:>7.2f} {r[8]:>8.1f} "
              f"{r[9]:>8} {r[10]:>7} {r[11]:>9} {us(r[12]):>14} {us(r[13]):>14} {r[14]:>9} "
              f"{r[2]:>10.0f} {r[3]:>8.1f}")
    for f in failures:
        print(f"* {f}")
    sys.stdout.flush()


def section_latency(args, work):
    print("\n## Agent-to-agent latency: zenoh_latency example\n")
    cmd = ["cargo", "run", "--release", "-q", "-p", "coop-bench", "--example", "zenoh_latency"]
    print("$ " + " ".join(cmd), flush=True)
    subprocess.run(cmd, cwd=ROOT, check=True)


def free_endpoint():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def direct_run(args, out_dir, log_dir, record):
    """Leader + 5 ch5 agents started by this script (no launcher), with or without --out.
    Returns ({label: cpu %}, {label: (ticks, overruns)}, other load, window s)."""
    ep = free_endpoint()
    common = ["--scenario", CH5, "--set", f"time.duration_s={args.record_seconds}"]
    if record:
        common += ["--out", out_dir]
    os.makedirs(log_dir, exist_ok=True)
    specs = [("leader", [os.path.join(args.bin_dir, "leader")] + common + ["--listen", ep])]
    for i in range(1, 6):
        specs.append((f"agent-{i}", [os.path.join(args.bin_dir, "agent")] + common
                      + ["--connect", ep, "--node", str(i)]))
    print("$ " + " ".join(specs[0][1]) + " &", flush=True)
    print("$ " + " ".join(specs[1][1]).replace("--node 1", "--node I") + " &  # I = 1..5",
          flush=True)
    procs = []
    sampler = CpuSampler([os.getpid()]).start()
    for label, cmd in specs:
        logf = open(os.path.join(log_dir, label + ".log"), "w")
        procs.append((label, subprocess.Popen(cmd, stdout=logf, stderr=subprocess.STDOUT,
                                              cwd=ROOT), logf))
        if label == "leader":
            time.sleep(0.3)
    failed = []
    for label, p, logf in procs:
        if p.wait() != 0:
            failed.append(f"{label} exited with {p.returncode}")
        logf.close()
    sampler.stop()
    if failed:
        raise RuntimeError("; ".join(failed) + f" (logs in {log_dir})")
    loops = {}
    for label, _, _ in procs:
        with open(os.path.join(log_dir, label + ".log")) as f:
            m = re.search(r"ticks (\d+), overruns (\d+)", f.read())
        loops[label] = (int(m.group(1)), int(m.group(2))) if m else (-1, -1)
    cpu, other, window = sampler.cpu(args.record_seconds)
    return cpu, loops, other, window


def section_recording(args, work):
    print("\n## Recording: writer throughput\n")
    cmd = ["cargo", "bench", "-q", "-p", "coop-bench", "--bench", "record"]
    print("$ " + " ".join(cmd), flush=True)
    bench = subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True)
    name = None
    for line in bench.stdout.splitlines():
        m = re.match(r"^(\S.*?)\s+time:", line)
        if m:
            name = m.group(1)
        m2 = re.match(r"^(\S+)$", line)
        if m2 and not line.startswith(("Benchmarking", "Found", "Gnuplot")):
            name = m2.group(1)
        if "thrpt:" in line:
            print(f"{name}: {line.strip()}")
    sys.stdout.flush()

    print("\n## Recording: CPU per process at 1 kHz, ch5 leader + 5 agents, off vs on\n")
    results = {}
    for record in (False, True):
        tag = "on" if record else "off"
        before = loadavg()
        cpu, loops, other, window = direct_run(
            args, os.path.join(work, f"record-{tag}"), os.path.join(work, f"record-{tag}-logs"),
            record)
        results[tag] = (cpu, loops, other, window, before)
    print(f"\nCPU in % of one core over the steady window\n")
    print(f"{'process':<9} {'off cpu %':>9} {'on cpu %':>9} {'on - off':>9} "
          f"{'overruns off/on':>15}")
    off, on = results["off"], results["on"]
    diffs = []
    for label in sorted(on[0], key=node_key):
        d = on[0][label] - off[0].get(label, float("nan"))
        if label != "leader":
            diffs.append(d)
        print(f"{label:<9} {off[0].get(label, float('nan')):>9.2f} {on[0][label]:>9.2f} "
              f"{d:>9.2f} {off[1][label][1]:>7}/{on[1][label][1]:<7}")
    print(f"{'agt mean':<9} {sum(off[0][k] for k in off[0] if k != 'leader') / 5:>9.2f} "
          f"{sum(on[0][k] for k in on[0] if k != 'leader') / 5:>9.2f} "
          f"{sum(diffs) / len(diffs):>9.2f}")
    for tag in ("off", "on"):
        r = results[tag]
        print(f"recording {tag}: load average before {r[4]}; other load {r[2]:.0f} % of one "
              f"core; window {r[3]:.1f} s")
    on_dir = os.path.join(work, "record-on")
    sizes = {n: os.path.getsize(os.path.join(on_dir, n)) for n in os.listdir(on_dir)
             if n.endswith(".mcap")}
    if sizes:
        print(f"MCAP sizes ({args.record_seconds} s): " + ", ".join(
            f"{n} {s / 1e6:.1f} MB" for n, s in sorted(sizes.items())))
    sys.stdout.flush()


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--only", default="loop,scaling,latency,recording",
                   help="comma-separated sections: loop, scaling, latency, recording")
    p.add_argument("--loop-seconds", type=float, default=60.0)
    p.add_argument("--load", type=int, default=0,
                   help="loop section: run this many busy processes beside the run")
    p.add_argument("--loop-configs", default="",
                   help="loop section: only the configurations whose title contains one of "
                        "these comma-separated words (default: all)")
    p.add_argument("--loop-timing-seconds", type=float, default=5.0,
                   help="per configuration of the loop_timing example")
    p.add_argument("--scaling-seconds", type=float, default=20.0)
    p.add_argument("--scaling-nodes", default="5,20,50")
    p.add_argument("--record-seconds", type=float, default=30.0)
    p.add_argument("--bin-dir", default=os.path.join(ROOT, "target", "release"))
    p.add_argument("--work", help="keep run directories here (default: a temporary dir, "
                   "deleted at the end)")
    args = p.parse_args()
    sections = [s.strip() for s in args.only.split(",") if s.strip()]
    known = {"loop": section_loop, "scaling": section_scaling, "latency": section_latency,
             "recording": section_recording}
    bad = [s for s in sections if s not in known]
    if bad:
        p.error(f"--only: unknown section(s) {', '.join(bad)} (known: {', '.join(known)})")
    try:
        args.scaling_nodes = [int(x) for x in args.scaling_nodes.split(",")]
    except ValueError:
        p.error(f"--scaling-nodes: expected comma-separated integers (got {args.scaling_nodes!r})")
    if any(n < 1 for n in args.scaling_nodes):
        p.error(f"--scaling-nodes: node counts must be >= 1 (got {args.scaling_nodes})")
    for b in ("coop", "agent", "leader"):
        if not os.access(os.path.join(args.bin_dir, b), os.X_OK):
            p.error(f"--bin-dir: {os.path.join(args.bin_dir, b)} is missing; build with "
                    "`cargo build --release --workspace --bins` (bench/runtime.sh does)")
    work = args.work or tempfile.mkdtemp(prefix="coop-bench-")
    os.makedirs(work, exist_ok=True)
    with open("/proc/cpuinfo") as f:
        model = next((l.split(":", 1)[1].strip() for l in f if l.startswith("model name")),
                     "unknown")
    print(f"machine: {os.cpu_count()} CPUs, {model}, kernel {os.uname().release}; "
          f"load average {loadavg()}; work dir {work}")
    try:
        for s in sections:
            known[s](args, work)
    finally:
        if not args.work:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    try:
        main()
    except (RuntimeError, subprocess.CalledProcessError) as e:
        print(f"bench/runtime.py: {e}", file=sys.stderr)
        sys.exit(1)
