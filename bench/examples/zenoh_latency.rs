//! One-way latency of coop's state path against raw Zenoh, between two processes on this
//! machine, in the embedded configuration (peer, loopback, multicast scouting off).
//!
//! ```text
//! cargo run --release -p coop-bench --example zenoh_latency -- [--seconds 10] [--rate-hz 1000]
//!     [--express true|false] [--congestion block|drop] [--cpu-latency-us US|off]
//!     [--publisher-priority P|off]
//! ```
//!
//! `--publisher-priority` (default 79, what `agent` and `leader` use with their default
//! `--rt-priority 80`) is the `SCHED_FIFO` priority of coop's publisher threads.
//!
//! `--cpu-latency-us` (default 0, as for `agent` and `leader`) holds the same PM QoS request
//! as the coop processes while both phases run (machine-wide), so both paths are measured
//! under the runtime's defaults; `off` measures the machine as it is.
//!
//! The process starts a copy of itself as the "pong" side and is the "ping" side. Both
//! measurements are round trips timed on ping's monotonic clock, one-way = RTT / 2, at the
//! same publish rate, payload size and QoS:
//! - raw: ping puts (NodeState-sized payload + 16-byte attachment) from a ticking thread;
//!   pong's subscriber callback puts the same bytes back; ping's callback takes the time.
//! - coop: ping's ticking thread (the "loop") pushes a `Sample` into a `Handoff`; the
//!   `StatePublisher` thread encodes and puts it; pong's `Inbox` validates it into a `Slot`
//!   and, the moment it is there, pushes it back (as pong's loop would at its next tick)
//!   through its own `Handoff`/`StatePublisher`; ping's `Inbox` validates the echo into a
//!   slot and takes the time. So each direction is coop's state path as the README defines
//!   it, "publish in j -> visible in i's slot": hand-off, publisher thread, encode, put,
//!   receive, validate (with each inbox's clock set, as an agent's is once it knows the
//!   start, so the sequence-number check is on the path), slot. (An earlier version also woke a reader thread on each side,
//!   a wake-up a real loop, which reads its slot on its own tick, does not pay.)
//!
//! The first second of each phase is warm-up and not counted.

use std::sync::atomic::{AtomicI64, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use common::sample::Sample;
use common::wire::NodeState;
use runtime::rt::handoff::Handoff;
use runtime::rt::sched::CpuLatencyHold;
use runtime::rt::slot::Slot;
use runtime::transport::attachment::Attachment;
use runtime::transport::keys::Scenario;
use runtime::transport::liveliness::{self, NeighbourWatch};
use runtime::transport::publisher::{PublishOptions, StatePublisher};
use runtime::transport::session::{self, TransportConfig};
use runtime::transport::stage::RxStage;
use runtime::transport::subscriber::{Edge, Inbox};
use runtime::transport::wall_clock_ns;
use zenoh::qos::CongestionControl;
use zenoh::{Session, Wait};

const SCENARIO: &str = "zenoh-latency";
const RAW_PING: &str = "bench/raw/ping";
const RAW_PONG: &str = "bench/raw/pong";
/// Send instants kept per phase, indexed by `seq % RING`; far more than the samples in flight.
const RING: usize = 1 << 14;
const WARMUP: Duration = Duration::from_secs(1);
const PING: u32 = 0;
const PONG: u32 = 1;

type AnyResult<T> = Result<T, Box<dyn std::error::Error + Send + Sync>>;

/// Command-line options shared by both roles.
#[derive(Clone, Debug)]
struct Opts {
    pong: bool,
    connect: Option<String>,
    seconds: f64,
    rate_hz: f64,
    publish: PublishOptions,
    cpu_latency_us: Option<u32>,
}

impl Opts {
    fn parse() -> AnyResult<Opts> {
        let mut o = Opts {
            pong: false,
            connect: None,
            seconds: 10.0,
            rate_hz: 1000.0,
            publish: PublishOptions::default(),
            cpu_latency_us: Some(0),
        };
        o.publish.thread_priority = Some(79);
        let mut args = std::env::args().skip(1);
        while let Some(flag) = args.next() {
            let mut value = || args.next().ok_or_else(|| format!("{flag} needs a value"));
            match flag.as_str() {
                "--role" => match value()?.as_str() {
                    "pong" => o.pong = true,
                    "ping" => o.pong = false,
                    r => return Err(format!("--role {r}: expected ping or pong").into()),
                },
                "--connect" => o.connect = Some(value()?),
                "--seconds" => o.seconds = positive(&flag, &value()?)?,
                "--rate-hz" => o.rate_hz = positive(&flag, &value()?)?,
                "--express" => {
                    o.publish.express = value()?
                        .parse()
                        .map_err(|e| format!("--express: {e} (true or false)"))?
                }
                "--congestion" => {
                    o.publish.congestion = match value()?.as_str() {
                        "block" => CongestionControl::Block,
                        "drop" => CongestionControl::Drop,
                        c => return Err(format!("--congestion {c}: expected block or drop").into()),
                    }
                }
                "--publisher-priority" => {
                    o.publish.thread_priority = number_or_off(&flag, &value()?)?
                }
                "--cpu-latency-us" => o.cpu_latency_us = number_or_off(&flag, &value()?)?,
                f => return Err(format!("unknown flag {f}").into()),
            }
        }
        Ok(o)
    }

    /// Flags that the pong child must share with ping.
    fn child_args(&self, connect: &str) -> Vec<String> {
        vec![
            "--role".into(),
            "pong".into(),
            "--connect".into(),
            connect.into(),
            "--express".into(),
            self.publish.express.to_string(),
            "--congestion".into(),
            match self.publish.congestion {
                CongestionControl::Drop => "drop".into(),
                _ => "block".into(),
            },
            "--publisher-priority".into(),
            self.publish
                .thread_priority
                .map_or("off".into(), |p| p.to_string()),
            // Pong's inbox judges ping's sequence numbers by this rate.
            "--rate-hz".into(),
            self.rate_hz.to_string(),
        ]
    }
}

/// A whole number, or `off` for none.
fn number_or_off<T: std::str::FromStr>(flag: &str, v: &str) -> AnyResult<Option<T>> {
    if v == "off" {
        return Ok(None);
    }
    v.parse()
        .map(Some)
        .map_err(|_| format!("{flag} {v}: expected a whole number or off").into())
}

/// A number > 0 (NaN fails).
fn positive(flag: &str, v: &str) -> AnyResult<f64> {
    match v.parse::<f64>() {
        Ok(x) if x > 0.0 && x.is_finite() => Ok(x),
        _ => Err(format!("{flag} {v}: expected a number > 0").into()),
    }
}

fn main() -> AnyResult<()> {
    let opts = Opts::parse()?;
    if opts.pong {
        pong(&opts)
    } else {
        ping(&opts)
    }
}

/// The payload both phases carry: a NodeState of a 2-DOF agent with q, q', q''.
fn bench_sample(node: u32) -> Sample {
    let mut s = Sample::zeros(node, 2, 3);
    s.x[0][0] = 0.5;
    s
}

/// Declares a publisher with the QoS under test.
fn raw_publisher(
    session: &Session,
    key: &'static str,
    o: &PublishOptions,
) -> AnyResult<zenoh::pubsub::Publisher<'static>> {
    session
        .declare_publisher(key)
        .congestion_control(o.congestion)
        .express(o.express)
        .priority(o.priority)
        .wait()
}

/// Writes into the neighbour slot, as the runtime's stage does, then acts at once on the
/// written sample: the instant a sample is "visible in the slot", which is where coop's
/// state path ends (a real loop reads it at its next tick, whenever that is).
struct SlotThen<F: Fn(&Sample) + Send + Sync> {
    slot: Slot<Sample>,
    then: F,
}

impl<F: Fn(&Sample) + Send + Sync> RxStage for SlotThen<F> {
    fn deliver(&self, _source: u32, sample: Sample, _rx_wall_ns: i64, _payload: &[u8]) {
        self.slot.write(sample);
        (self.then)(&sample);
    }
}

/// One-way latencies measured at the receiver against the sender's CLOCK_REALTIME stamp
/// (both processes on this machine read the same clock), ns. Arrivals in the first
/// [`WARMUP`] after the first one are not counted.
#[derive(Default)]
struct OneWay {
    first_ns: AtomicI64,
    latencies: Mutex<Vec<u64>>,
}

impl OneWay {
    fn record(&self, stamp_ns: i64) {
        let now = wall_clock_ns();
        let first =
            match self
                .first_ns
                .compare_exchange(0, now, Ordering::AcqRel, Ordering::Acquire)
            {
                Ok(_) => now,
                Err(first) => first,
            };
        if now - first >= WARMUP.as_nanos() as i64 {
            self.latencies
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .push(now.saturating_sub(stamp_ns).max(0) as u64);
        }
    }

    fn sorted(&self) -> Vec<u64> {
        let mut r = std::mem::take(
            &mut *self
                .latencies
                .lock()
                .unwrap_or_else(PoisonError::into_inner),
        );
        r.sort_unstable();
        r
    }
}

/// The echo side: raw callback echo, and a coop loop echoing what it sees in its slot.
/// Runs until ping's liveliness token disappears.
fn pong(o: &Opts) -> AnyResult<()> {
    let connect = o.connect.clone().ok_or("pong needs --connect")?;
    let session = session::open(&TransportConfig::Embedded {
        listen: vec![],
        connect: vec![connect],
    })?;
    let scenario = Scenario::new(SCENARIO)?;

    // Raw echo.
    let raw_back = raw_publisher(&session, RAW_PONG, &o.publish)?;
    let raw_arrivals = Arc::new(OneWay::default());
    let raw_cb = Arc::clone(&raw_arrivals);
    let _raw = session
        .declare_subscriber(RAW_PING)
        .callback(move |s| {
            if let Some(a) = s
                .attachment()
                .and_then(|a| Attachment::decode(&a.to_bytes()).ok())
            {
                raw_cb.record(a.stamp_ns);
            }
            let put = raw_back.put(s.payload().clone());
            let put = match s.attachment() {
                Some(a) => put.attachment(a.clone()),
                None => put,
            };
            if let Err(e) = put.wait() {
                eprintln!("pong: raw echo failed: {e}");
            }
        })
        .wait()?;

    // Coop echo: Inbox -> slot -> (as the loop would) Handoff -> StatePublisher.
    let queue = Arc::new(Handoff::new(64)?);
    let publisher = StatePublisher::spawn(
        &session,
        &scenario,
        PONG,
        Arc::clone(&queue),
        o.publish,
        None,
    )?;
    let coop_arrivals = Arc::new(OneWay::default());
    let stage = {
        let (queue, arrivals) = (Arc::clone(&queue), Arc::clone(&coop_arrivals));
        Arc::new(SlotThen {
            slot: Slot::new(bench_sample(PING)),
            then: move |s: &Sample| {
                arrivals.record(s.stamp_ns);
                let mut back = *s;
                back.node = PONG;
                queue.push(back);
            },
        })
    };
    let inbox = Inbox::declare(
        &session,
        &scenario,
        (
            vec![Edge {
                source: PING,
                stage,
            }],
            (2, 3),
            None,
        ),
        None,
    )?;
    // As an agent does once it knows the start: from here on every sample's number is
    // judged against this clock (ping's coop phase starts later, so its numbers are inside).
    inbox.set_clock(wall_clock_ns(), 1.0 / o.rate_hz);
    let watch = NeighbourWatch::declare(&session, &scenario, &[PING])?;
    let _token = liveliness::announce(&session, &scenario, PONG)?;
    while watch.losses() == 0 {
        std::thread::sleep(Duration::from_millis(100));
    }
    publisher.shutdown();
    print_table(
        "pong: one-way latency ping -> pong, CLOCK_REALTIME send stamp to arrival \
         (raw: subscriber callback; coop: neighbour slot written), µs",
        &[
            ("raw zenoh", None, &raw_arrivals.sorted()),
            ("coop", None, &coop_arrivals.sorted()),
        ],
        1e3,
    );
    Ok(())
}

/// Send instants and round-trip times of one phase, shared by the sending and the timing
/// threads. Clock: ping's monotonic clock, ns since `t0`.
struct Phase {
    t0: Instant,
    /// Send instant by `seq % RING`.
    sent_at: Vec<AtomicU64>,
    /// Samples with `seq >= timed_from` are timed (after the warm-up).
    timed_from: AtomicU64,
    /// Echoes received, timed or not.
    echoes: AtomicU64,
    rtts: Mutex<Vec<u64>>,
}

impl Phase {
    fn new(capacity: usize) -> Arc<Phase> {
        Arc::new(Phase {
            t0: Instant::now(),
            sent_at: (0..RING).map(|_| AtomicU64::new(0)).collect(),
            timed_from: AtomicU64::new(u64::MAX),
            echoes: AtomicU64::new(0),
            rtts: Mutex::new(Vec::with_capacity(capacity)),
        })
    }

    fn now(&self) -> u64 {
        self.t0.elapsed().as_nanos() as u64
    }

    fn sent(&self, seq: u64) {
        self.sent_at[seq as usize % RING].store(self.now(), Ordering::Release);
    }

    fn echo(&self, seq: u64) {
        self.echoes.fetch_add(1, Ordering::Relaxed);
        if seq >= self.timed_from.load(Ordering::Acquire) {
            let rtt = self
                .now()
                .saturating_sub(self.sent_at[seq as usize % RING].load(Ordering::Acquire));
            self.rtts
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .push(rtt);
        }
    }

    /// Sorted round-trip times, ns.
    fn sorted_rtts(&self) -> Vec<u64> {
        let mut r = std::mem::take(&mut *self.rtts.lock().unwrap_or_else(PoisonError::into_inner));
        r.sort_unstable();
        r
    }
}

/// (p50, p90, p99, max) of sorted ns values divided by `divisor` (1e3: µs; 2e3: µs of RTT/2).
fn percentiles(sorted: &[u64], divisor: f64) -> [f64; 4] {
    let n = sorted.len();
    if n == 0 {
        return [f64::NAN; 4];
    }
    let q = |p: f64| sorted[((n as f64 * p) as usize).min(n - 1)] as f64 / divisor;
    [q(0.50), q(0.90), q(0.99), sorted[n - 1] as f64 / divisor]
}

/// Prints raw and coop rows (name, samples sent if known, sorted ns values) and their ratio.
fn print_table(title: &str, rows: &[(&str, Option<u64>, &[u64]); 2], divisor: f64) {
    println!("{title}");
    println!(
        "{:<10} {:>6} {:>6} {:>8} {:>8} {:>8} {:>8}",
        "path", "sent", "timed", "p50", "p90", "p99", "max"
    );
    let mut q = [[0.0; 4]; 2];
    for (i, (name, sent, values)) in rows.iter().enumerate() {
        q[i] = percentiles(values, divisor);
        let sent = sent.map_or("-".to_owned(), |n| n.to_string());
        println!(
            "{name:<10} {sent:>6} {:>6} {:>8.1} {:>8.1} {:>8.1} {:>8.1}",
            values.len(),
            q[i][0],
            q[i][1],
            q[i][2],
            q[i][3]
        );
    }
    println!(
        "{:<10} {:>6} {:>6} {:>8.2} {:>8.2} {:>8.2} {:>8.2}",
        "coop/raw",
        "",
        "",
        q[1][0] / q[0][0],
        q[1][1] / q[0][1],
        q[1][2] / q[0][2],
        q[1][3] / q[0][3]
    );
}

/// Calls `send(seq)` at `rate_hz` on absolute deadlines: first a warm-up of at least
/// [`WARMUP`] that lasts until an echo came back (at most 20 s), then `seconds` of timed
/// samples. Returns how many timed samples were sent.
fn tick(o: &Opts, phase: &Phase, mut send: impl FnMut(u64)) -> AnyResult<u64> {
    let period = Duration::from_secs_f64(1.0 / o.rate_hz);
    let start = Instant::now();
    let mut seq = 0u64;
    let mut step = |seq: u64| {
        let due = start + period.mul_f64(seq as f64);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        phase.sent(seq);
        send(seq);
    };
    while start.elapsed() < WARMUP || phase.echoes.load(Ordering::Relaxed) == 0 {
        if start.elapsed() > Duration::from_secs(20) {
            return Err("no echo from pong within 20 s".into());
        }
        step(seq);
        seq += 1;
    }
    phase.timed_from.store(seq, Ordering::Release);
    let timed = (o.seconds * o.rate_hz) as u64;
    for _ in 0..timed {
        step(seq);
        seq += 1;
    }
    // Let the last echoes come home.
    std::thread::sleep(Duration::from_millis(200));
    Ok(timed)
}

fn ping(o: &Opts) -> AnyResult<()> {
    let _cpu_latency = o.cpu_latency_us.map(|us| {
        let hold = CpuLatencyHold::request(us);
        println!("cpu latency request {us} us: {:?}", hold.grant);
        hold
    });
    let endpoint = session::free_loopback_endpoint()?;
    let session = session::open(&TransportConfig::Embedded {
        listen: vec![endpoint.clone()],
        connect: vec![],
    })?;
    let scenario = Scenario::new(SCENARIO)?;
    let token = liveliness::announce(&session, &scenario, PING)?;
    let mut child = std::process::Command::new(std::env::current_exe()?)
        .args(o.child_args(&endpoint))
        .spawn()?;
    let result = ping_phases(o, &session, &scenario);
    // Ping's token going away ends pong; kill it if it lingers.
    drop(token);
    std::thread::sleep(Duration::from_millis(500));
    if child.try_wait()?.is_none() {
        child.kill()?;
    }
    child.wait()?;
    result
}

fn ping_phases(o: &Opts, session: &Session, scenario: &Scenario) -> AnyResult<()> {
    liveliness::Roster::declare(session, scenario)?.wait_for(&[PONG], Duration::from_secs(20))?;
    let sample = bench_sample(PING);
    let payload_len = NodeState::from_sample(&sample).encode().len();
    let capacity = (o.seconds * o.rate_hz) as usize;
    println!(
        "zenoh_latency: {} s per phase at {} Hz, payload {payload_len} B + 16 B attachment, \
         express {}, congestion {:?}, priority {:?}, coop publisher thread SCHED_FIFO {:?}",
        o.seconds,
        o.rate_hz,
        o.publish.express,
        o.publish.congestion,
        o.publish.priority,
        o.publish.thread_priority
    );

    // Raw: put -> pong callback -> put back -> ping callback.
    let raw = Phase::new(capacity);
    let raw_sent = {
        let _sub = {
            let raw = Arc::clone(&raw);
            session
                .declare_subscriber(RAW_PONG)
                .callback(move |s| {
                    if let Some(a) = s
                        .attachment()
                        .and_then(|a| Attachment::decode(&a.to_bytes()).ok())
                    {
                        raw.echo(a.seq);
                    }
                })
                .wait()?
        };
        let publisher = raw_publisher(session, RAW_PING, &o.publish)?;
        let payload = vec![0u8; payload_len];
        tick(o, &raw, |seq| {
            let att = Attachment {
                seq,
                stamp_ns: wall_clock_ns(),
            };
            if let Err(e) = publisher
                .put(payload.clone())
                .attachment(att.encode())
                .wait()
            {
                eprintln!("ping: raw put failed: {e}");
            }
        })?
    };

    // Coop: loop -> Handoff -> StatePublisher -> ... pong ... -> Inbox -> Slot -> reader.
    let coop = Phase::new(capacity);
    let (coop_sent, dropped, failed) = {
        let echoes = Arc::clone(&coop);
        let inbox = Inbox::declare(
            session,
            scenario,
            (
                vec![Edge {
                    source: PONG,
                    stage: Arc::new(SlotThen {
                        slot: Slot::new(bench_sample(PONG)),
                        then: move |s: &Sample| echoes.echo(s.seq),
                    }),
                }],
                (2, 3),
                None,
            ),
            None,
        )?;
        // The echoes carry ping's numbers, one per period from here on.
        inbox.set_clock(wall_clock_ns(), 1.0 / o.rate_hz);
        let queue = Arc::new(Handoff::new(64)?);
        let publisher =
            StatePublisher::spawn(session, scenario, PING, Arc::clone(&queue), o.publish, None)?;
        let sent = tick(o, &coop, |seq| {
            let mut s = sample;
            s.seq = seq;
            s.stamp_ns = wall_clock_ns();
            queue.push(s);
        })?;
        let stats = publisher.shutdown();
        let rejected = inbox.stats()[0].rejected_total();
        if rejected > 0 {
            println!(
                "coop: {rejected} echoes rejected: {:?}",
                inbox.stats()[0].last_rejection()
            );
        }
        (sent, queue.dropped(), stats.failed())
    };

    print_table(
        &format!(
            "ping: one-way latency = RTT/2 on ping's monotonic clock, µs \
             (coop: {dropped} hand-off drops, {failed} failed puts)"
        ),
        &[
            ("raw zenoh", Some(raw_sent), &raw.sorted_rtts()),
            ("coop", Some(coop_sent), &coop.sorted_rtts()),
        ],
        2e3,
    );
    Ok(())
}
