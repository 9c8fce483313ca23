//! Loop timing benchmark: runs the real-time loop with a synthetic step under each sleep policy,
//! with and without SCHED_FIFO (and optionally with a competing CPU load), and prints wake
//! lateness, compute time and overruns per configuration.
//!
//! ```text
//! cargo run --release -p coop-bench --example loop_timing -- --seconds 10 --hz 1000 [--load]
//! ```
//!
//! | flag            | default | meaning                                                      |
//! |-----------------|---------|--------------------------------------------------------------|
//! | `--seconds S`   | 10      | run time per configuration                                   |
//! | `--hz F`        | 1000    | loop rate                                                    |
//! | `--compute-us C`| 20      | busy work per step, µs (calibrated arithmetic, not a sleep)  |
//! | `--spin-us U`   | 50      | spin window of `sleep_then_spin`                             |
//! | `--priority P`  | 80      | SCHED_FIFO priority of the "rt" configurations               |
//! | `--load`        | off     | also run every configuration with one busy thread per core   |
//!
//! Lateness is wake time minus the tick's deadline `start + index * period`; for the naive
//! baseline (sleep one period after each step) that is the drift from the ideal grid. The last
//! column is p99 lateness divided by the naive baseline's p99 in the same rt/load group.
//! Non-rt configurations run first because `mlockall` (requested with FIFO) is process-wide.

use std::hint::black_box;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use runtime::rt::sleep_policy::SleepPolicy;
use runtime::rt::{spawn_loop, Flow, LoopConfig, LoopStats, Tick};

struct Args {
    seconds: f64,
    hz: f64,
    compute_us: f64,
    spin_us: u64,
    priority: i32,
    load: bool,
}

fn parse_args() -> Result<Args, String> {
    let mut args = Args {
        seconds: 10.0,
        hz: 1000.0,
        compute_us: 20.0,
        spin_us: 50,
        priority: 80,
        load: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        if flag == "--load" {
            args.load = true;
            continue;
        }
        let value = it.next().ok_or_else(|| format!("{flag} needs a value"))?;
        let number = |what: &str| -> Result<f64, String> {
            match value.parse::<f64>() {
                Ok(v) if v > 0.0 && v.is_finite() => Ok(v),
                _ => Err(format!("{what} must be a positive number (got {value:?})")),
            }
        };
        match flag.as_str() {
            "--seconds" => args.seconds = number("--seconds")?,
            "--hz" => args.hz = number("--hz")?,
            "--compute-us" => args.compute_us = number("--compute-us")?,
            "--spin-us" => args.spin_us = number("--spin-us")? as u64,
            "--priority" => args.priority = number("--priority")? as i32,
            other => return Err(format!("unknown flag {other:?} (see the doc comment)")),
        }
    }
    Ok(args)
}

/// Arithmetic the optimiser cannot remove: `iterations` dependent multiply-adds.
fn work(iterations: u64) -> f64 {
    let mut x = black_box(1.000_000_1f64);
    for _ in 0..iterations {
        x = black_box(x * 1.000_000_1 + 1e-9);
    }
    x
}

/// Iterations of [`work`] taking about `us` microseconds on this machine (best of 20 tries).
fn calibrate(us: f64) -> u64 {
    const PROBE: u64 = 200_000;
    let best = (0..20)
        .map(|_| {
            let t = Instant::now();
            black_box(work(PROBE));
            t.elapsed().as_nanos() as f64
        })
        .fold(f64::INFINITY, f64::min);
    ((us * 1e3) * PROBE as f64 / best).round().max(1.0) as u64
}

/// One busy thread per core, touching a 4 MiB buffer so that caches suffer too.
fn start_load(stop: &Arc<AtomicBool>) -> Vec<std::thread::JoinHandle<()>> {
    let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
    (0..cores)
        .map(|_| {
            let stop = Arc::clone(stop);
            std::thread::spawn(move || {
                let mut buffer = vec![0u8; 4 << 20];
                let mut i = 0usize;
                while !stop.load(Ordering::Relaxed) {
                    black_box(work(10_000));
                    for b in buffer.iter_mut().skip(i % 64).step_by(64) {
                        *b = b.wrapping_add(1);
                    }
                    i += 1;
                }
                black_box(&buffer);
            })
        })
        .collect()
}

fn run(args: &Args, policy: SleepPolicy, rt: bool, iterations: u64) -> Result<LoopStats, String> {
    let period_ns = (1e9 / args.hz).round() as u64;
    let cfg = LoopConfig {
        sleep: policy,
        realtime: rt.then_some(args.priority),
        lock_memory: rt,
        max_ticks: Some((args.seconds * args.hz).round() as u64),
        ..LoopConfig::new("loop-timing", period_ns)
    };
    let handle = spawn_loop(cfg, move |_: &Tick| {
        black_box(work(iterations));
        Flow::Continue
    })
    .map_err(|e| e.to_string())?;
    if rt && handle.realtime_report().any_refused() {
        eprintln!("note: {}", handle.realtime_report());
    }
    handle.join().map_err(|e| e.to_string())
}

fn us(ns: u64) -> f64 {
    ns as f64 / 1e3
}

fn main() {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("loop_timing: {e}");
            std::process::exit(2);
        }
    };
    let iterations = calibrate(args.compute_us);
    println!(
        "loop_timing: {} Hz, {} s per configuration, ~{} µs busy step ({iterations} iterations), \
         {} cores; times in µs",
        args.hz,
        args.seconds,
        args.compute_us,
        std::thread::available_parallelism().map_or(0, |n| n.get()),
    );
    let policies = [
        SleepPolicy::Naive,
        SleepPolicy::Sleep,
        SleepPolicy::SleepThenSpin {
            spin_ns: args.spin_us * 1000,
        },
        SleepPolicy::Spin,
    ];
    println!(
        "{:<22} {:>3} {:>4} {:>6} {:>10} {:>10} {:>10} {:>9} {:>9} {:>8} {:>7} {:>10} {:>9}",
        "policy",
        "rt",
        "load",
        "ticks",
        "late p50",
        "late p99",
        "late max",
        "cpu p50",
        "cpu p99",
        "overruns",
        "skipped",
        "jitter p99",
        "p99/naive"
    );
    let loads: &[bool] = if args.load { &[false, true] } else { &[false] };
    for &load in loads {
        let stop_load = Arc::new(AtomicBool::new(false));
        let load_threads = if load {
            start_load(&stop_load)
        } else {
            Vec::new()
        };
        for rt in [false, true] {
            let mut naive_p99 = None;
            for policy in policies {
                let stats = match run(&args, policy, rt, iterations) {
                    Ok(s) => s,
                    Err(e) => {
                        eprintln!("loop_timing: {policy}: {e}");
                        std::process::exit(1);
                    }
                };
                let late = stats.lateness.summary();
                let cpu = stats.compute.summary();
                let jitter = stats.period_jitter.summary();
                let base = *naive_p99.get_or_insert(late.p99_ns.max(1));
                let granted = if rt && !stats.realtime.fifo.is_refused() {
                    "yes"
                } else if rt {
                    "REF"
                } else {
                    "no"
                };
                println!(
                    "{:<22} {:>3} {:>4} {:>6} {:>10.1} {:>10.1} {:>10.1} {:>9.1} {:>9.1} {:>8} \
                     {:>7} {:>10.1} {:>9.2e}",
                    policy.to_string(),
                    granted,
                    if load { "yes" } else { "no" },
                    stats.ticks_run,
                    us(late.p50_ns),
                    us(late.p99_ns),
                    us(late.max_ns),
                    us(cpu.p50_ns),
                    us(cpu.p99_ns),
                    stats.overruns,
                    stats.skipped,
                    us(jitter.p99_ns),
                    late.p99_ns as f64 / base as f64,
                );
            }
        }
        stop_load.store(true, Ordering::Relaxed);
        for t in load_threads {
            if t.join().is_err() {
                eprintln!("loop_timing: a load thread panicked");
            }
        }
    }
}
