//! Helpers shared by the acceptance tests in `tests/tests/`, which start the real `coop`,
//! `leader` and `agent` binaries: where the binaries and scenarios are, a per-test run
//! directory, spawning with captured output and a bounded wait, finding a run's processes
//! in `/proc`, and reading what a run wrote.
//!
//! Every process-heavy test holds [`serial`] for its whole life: a run is six real-time
//! processes, and the CI machine has two cores, so two runs at once would only measure the
//! machine. Test binaries already run one after another under `cargo test`; the lock
//! serialises the tests inside one binary when the harness runs them on several threads.

use runtime::process::ProcessReport;
use runtime::record::{topics, Decoded, LoopStats, ProcessRole, Recording};
use std::collections::BTreeMap;
use std::ffi::OsStr;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The lock every test that starts processes holds (see the module doc).
static SERIAL: Mutex<()> = Mutex::new(());

/// Takes the process-test lock; a test that failed while holding it does not poison the
/// others.
pub fn serial() -> MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(PoisonError::into_inner)
}

/// The workspace root (the parent of this crate's directory).
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ has a parent")
        .to_path_buf()
}

/// `scenarios/<file>` of the workspace, as an absolute path.
pub fn scenario_path(file: &str) -> PathBuf {
    repo_root().join("scenarios").join(file)
}

/// A workspace binary (`coop`, `agent`, `leader`) in the target directory this test was
/// built into: the test executable is `target/<profile>/deps/<name>-<hash>`, the binaries
/// are in `target/<profile>/`. Panics with what to do when it is missing.
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("path of the test executable");
    let profile_dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("the test executable lives in target/<profile>/deps/");
    let path = profile_dir.join(name);
    assert!(
        path.is_file(),
        "binary {} not found: run the tests with `tests/run`, which builds it",
        path.display()
    );
    path
}

/// A fresh run directory under the system temp dir, removed when dropped unless the
/// test failed (then it is kept and its path printed) or `COOP_KEEP_TEST_RUNS=1`.
pub struct RunDir {
    path: PathBuf,
}

impl RunDir {
    /// Creates `<tmp>/coop-tests-<label>-<pid>-<n>`.
    pub fn new(label: &str) -> RunDir {
        static COUNTER: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let n = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let path =
            std::env::temp_dir().join(format!("coop-tests-{label}-{}-{n}", std::process::id()));
        if path.exists() {
            std::fs::remove_dir_all(&path).expect("remove a stale run directory");
        }
        std::fs::create_dir_all(&path).expect("create the run directory");
        RunDir { path }
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// `<dir>/<name>`.
    pub fn join(&self, name: &str) -> PathBuf {
        self.path.join(name)
    }

    /// The directory as a string, as it appears in the processes' command lines.
    pub fn arg(&self) -> String {
        self.path.display().to_string()
    }
}

impl Drop for RunDir {
    fn drop(&mut self) {
        let keep = std::env::var("COOP_KEEP_TEST_RUNS").is_ok_and(|v| v == "1");
        if std::thread::panicking() || keep {
            eprintln!("run directory kept: {}", self.path.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.path);
        }
    }
}

/// What a finished process printed and how it ended.
pub struct Output {
    /// Exit status.
    pub status: ExitStatus,
    /// Everything on stdout.
    pub stdout: String,
    /// Everything on stderr.
    pub stderr: String,
}

impl Output {
    /// stdout then stderr, for assertions on either and for failure messages.
    pub fn text(&self) -> String {
        format!(
            "--- stdout ---\n{}\n--- stderr ---\n{}",
            self.stdout, self.stderr
        )
    }
}

/// A spawned process whose output is being collected.
pub struct Spawned {
    child: Child,
    what: String,
    out_dir: Option<String>,
    stdout: Option<JoinHandle<String>>,
    stderr: Option<JoinHandle<String>>,
}

fn collect(mut pipe: impl Read + Send + 'static) -> JoinHandle<String> {
    std::thread::spawn(move || {
        let mut bytes = Vec::new();
        let _ = pipe.read_to_end(&mut bytes);
        String::from_utf8_lossy(&bytes).into_owned()
    })
}

/// Starts `cmd` with stdout and stderr captured. `out_dir`, when given, is the run
/// directory in the command lines of every process it starts: if the wait times out, they
/// are all killed so that a hung test leaves nothing behind.
pub fn spawn(mut cmd: Command, out_dir: Option<&RunDir>) -> Spawned {
    let what = format!("{cmd:?}");
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {what}: {e}"));
    let stdout = Some(collect(child.stdout.take().expect("piped")));
    let stderr = Some(collect(child.stderr.take().expect("piped")));
    Spawned {
        child,
        what,
        out_dir: out_dir.map(RunDir::arg),
        stdout,
        stderr,
    }
}

impl Spawned {
    /// Process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Waits for the end, at most `timeout` (a guard against hanging, not a speed check:
    /// pick it generously). On timeout kills it and every process of its run directory,
    /// and panics with the output so far.
    pub fn wait(mut self, timeout: Duration) -> Output {
        let deadline = Instant::now() + timeout;
        let status = loop {
            match self.child.try_wait() {
                Ok(Some(st)) => break Some(st),
                Ok(None) if Instant::now() >= deadline => break None,
                Ok(None) => std::thread::sleep(Duration::from_millis(20)),
                Err(e) => panic!("waiting for {}: {e}", self.what),
            }
        };
        let Some(status) = status else {
            let _ = self.child.kill();
            if let Some(dir) = &self.out_dir {
                for pid in pids_of_run(dir) {
                    send_signal(pid, libc::SIGKILL);
                }
            }
            let st = self.child.wait().expect("reap after kill");
            let out = self.finish(st);
            panic!(
                "{} did not end within {timeout:?}; killed it\n{}",
                self.what,
                out.text()
            );
        };
        self.finish(status)
    }

    fn finish(&mut self, status: ExitStatus) -> Output {
        let join = |h: Option<JoinHandle<String>>| {
            h.map_or(String::new(), |h| h.join().unwrap_or_default())
        };
        Output {
            status,
            stdout: join(self.stdout.take()),
            stderr: join(self.stderr.take()),
        }
    }
}

impl Drop for Spawned {
    fn drop(&mut self) {
        // A test that panicked before waiting must not leave its processes running.
        if matches!(self.child.try_wait(), Ok(None)) {
            let _ = self.child.kill();
            let _ = self.child.wait();
            if let Some(dir) = &self.out_dir {
                for pid in pids_of_run(dir) {
                    send_signal(pid, libc::SIGKILL);
                }
            }
        }
    }
}

/// `coop launch <scenario> --duration <duration_s> --out <dir>` plus `extra` arguments,
/// started with the workspace root as the working directory.
pub fn coop_launch(scenario: &str, duration_s: f64, dir: &RunDir, extra: &[&str]) -> Spawned {
    let mut cmd = Command::new(bin("coop"));
    // In a process group of its own, as a shell starts a command, so that a test can send
    // a signal to the group as a terminal does ([`send_group_signal`]).
    std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
    cmd.current_dir(repo_root())
        .arg("launch")
        .arg(scenario_path(scenario))
        .args(["--duration", &duration_s.to_string(), "--out", &dir.arg()])
        .args(extra);
    spawn(cmd, Some(dir))
}

/// The leader (node 0) and agents `1..=agents` of `scenario`, started by hand (not by a
/// launcher, so that one that dies does not stop the others) for `duration_s`, recording
/// into `dir`, at normal scheduling priority, each joining the network with
/// `net(node)`'s arguments.
pub fn start_by_hand(
    (scenario, agents): (&str, u32),
    dir: &RunDir,
    duration_s: f64,
    net: impl Fn(u32) -> Vec<std::ffi::OsString>,
) -> Vec<Spawned> {
    (0..=agents)
        .map(|i| {
            let mut c = Command::new(bin(if i == 0 { "leader" } else { "agent" }));
            c.current_dir(repo_root())
                .arg("--scenario")
                .arg(scenario_path(scenario))
                .args(["--set", &format!("time.duration_s={duration_s}")])
                .args(["--rt-priority", "0", "--out", &dir.arg()])
                .args(net(i));
            if i > 0 {
                c.args(["--node", &i.to_string()]);
            }
            spawn(c, Some(dir))
        })
        .collect()
}

/// `coop sim scenarios/<scenario> --set time.duration_s=<duration_s>` plus `extra`, from
/// the workspace root, which must succeed.
pub fn coop_sim(scenario: &str, duration_s: f64, extra: &[&OsStr]) {
    let out = Command::new(bin("coop"))
        .current_dir(repo_root())
        .arg("sim")
        .arg(scenario_path(scenario))
        .args(["--set", &format!("time.duration_s={duration_s}")])
        .args(extra)
        .output()
        .expect("run coop sim");
    assert!(
        out.status.success(),
        "coop sim failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `coop analyze <run> --out <run>/analysis --no-plots`, which must succeed: its stdout
/// and stderr together, and the analysis directory.
pub fn coop_analyze(run: &RunDir) -> (String, PathBuf) {
    let analysis = run.join("analysis");
    let out = Command::new(bin("coop"))
        .arg("analyze")
        .arg(run.path())
        .arg("--out")
        .arg(&analysis)
        .arg("--no-plots")
        .output()
        .expect("run coop analyze");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "coop analyze failed:\n{text}");
    (text, analysis)
}

/// `coop replay` of `inputs` (a run directory or files) with `extra` flags: its exit
/// status, stdout and stderr.
pub fn coop_replay(inputs: &Path, extra: &[&str]) -> (ExitStatus, String, String) {
    let out = Command::new(bin("coop"))
        .arg("replay")
        .arg(inputs)
        .args(extra)
        .output()
        .expect("run coop replay");
    let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
    (out.status, text(&out.stdout), text(&out.stderr))
}

/// Polls `f` every 50 ms until it returns `Some`, at most `timeout`; panics naming `what`
/// on timeout.
pub fn wait_for<T>(what: &str, timeout: Duration, mut f: impl FnMut() -> Option<T>) -> T {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(
            Instant::now() < deadline,
            "timed out after {timeout:?} waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Command line of process `pid` as its arguments (empty for a zombie or a process that
/// has gone).
pub fn cmdline(pid: u32) -> Vec<String> {
    std::fs::read(format!("/proc/{pid}/cmdline"))
        .map(|b| {
            b.split(|c| *c == 0)
                .filter(|a| !a.is_empty())
                .map(|a| String::from_utf8_lossy(a).into_owned())
                .collect()
        })
        .unwrap_or_default()
}

/// Every live process (not this one) with `out_dir` as an argument: the processes of one
/// test's run, found by its unique run directory.
pub fn pids_of_run(out_dir: &str) -> Vec<u32> {
    let me = std::process::id();
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    entries
        .filter_map(|e| e.ok()?.file_name().to_str()?.parse::<u32>().ok())
        .filter(|&pid| pid != me && cmdline(pid).iter().any(|a| a == out_dir))
        .collect()
}

/// The pid of the `agent --node <node>` process of the run in `dir`, if running.
pub fn agent_pid(dir: &RunDir, node: u32) -> Option<u32> {
    let node = node.to_string();
    pid_of(dir, "/agent", |args| {
        args.windows(2).any(|w| w[0] == "--node" && w[1] == node)
    })
}

/// The first process of the run in `dir` whose program ends with `program` and whose
/// arguments satisfy `also`.
fn pid_of(dir: &RunDir, program: &str, also: impl Fn(&[String]) -> bool) -> Option<u32> {
    pids_of_run(&dir.arg()).into_iter().find(|&pid| {
        let args = cmdline(pid);
        args.first().is_some_and(|a| a.ends_with(program)) && also(&args)
    })
}

/// The pid of the leader process of the run in `dir`, if it is running.
pub fn leader_pid(dir: &RunDir) -> Option<u32> {
    pid_of(dir, "/leader", |_| true)
}

/// Sends signal `sig` to `pid`.
pub fn send_signal(pid: u32, sig: i32) {
    // SAFETY: kill(2) has no memory-safety preconditions.
    unsafe {
        libc::kill(pid as i32, sig);
    }
}

/// Sends `sig` to every process of the process group `pgid`, as a terminal sends Ctrl-C's
/// SIGINT to its foreground group.
pub fn send_group_signal(pgid: u32, sig: i32) {
    // SAFETY: kill(2) has no memory-safety preconditions.
    unsafe {
        libc::kill(-(pgid as i32), sig);
    }
}

/// The ControlStep messages of `node` in the (possibly unfinished) MCAP file `path`, as
/// `(log_time ns, scenario t s, plant state)`, in file order. A file not created yet
/// reads as empty.
pub fn control_steps(path: &Path, scenario: &str, node: u32) -> Vec<(u64, f64, Vec<f64>)> {
    let Ok(rec) = Recording::read(path) else {
        return Vec::new();
    };
    let topic = runtime::record::topics::control(scenario, node);
    rec.messages_on(&topic)
        .filter_map(|m| match m.decode() {
            Ok(Decoded::ControlStep(c)) => Some((m.log_time, c.t, c.state)),
            _ => None,
        })
        .collect()
}

/// Waits until agent `node` of the run in `dir` has recorded (flushed to its file) a
/// control step at scenario time `t_s` or later: the run is under way. The recorder
/// flushes every chunk interval (<= 1 s), so this lags the loop by up to that much.
pub fn wait_for_scenario_time(
    dir: &RunDir,
    scenario: &str,
    node: u32,
    t_s: f64,
    timeout: Duration,
) {
    let path = dir.join(&format!("agent-{node}.mcap"));
    wait_for(
        &format!(
            "agent {node} to record a control step at t >= {t_s} s in {}",
            path.display()
        ),
        timeout,
        || {
            control_steps(&path, scenario, node)
                .iter()
                .any(|s| s.1 >= t_s)
                .then_some(())
        },
    );
}

/// The end-of-run report `<dir>/<role>-<node>.report.json`.
pub fn read_report(dir: &Path, role: ProcessRole, node: u32) -> ProcessReport {
    ProcessReport::read(dir, role, node).unwrap_or_else(|e| panic!("{e:#}"))
}

/// The real-time rule, as the processes of a run in `dir` counted it (their counting
/// allocator, `runtime::rt::allocations`): the loop threads of the leader and of agents
/// `1..=agents` made no heap allocation from their first tick to their end; in their
/// reports, and in every `LoopStats` of every log of the run ([`check_loop_records`]).
pub fn assert_loops_never_allocated(dir: &Path, agents: u32) {
    let reports = std::iter::once(read_report(dir, ProcessRole::Leader, 0))
        .chain((1..=agents).map(|i| read_report(dir, ProcessRole::Agent, i)));
    for r in reports {
        assert_eq!(
            r.loop_stats.allocations,
            Some(0),
            "{:?} {}: heap allocations on the loop thread over {} ticks",
            r.role,
            r.node,
            r.loop_stats.ticks_run
        );
    }
    for f in mcap_files(dir) {
        for l in check_loop_records(&f) {
            assert_eq!(
                l.allocations,
                0,
                "{}: node {}'s LoopStats",
                f.display(),
                l.node
            );
        }
    }
}

/// The `LoopStats` records of the log `path`, checked: they decode, there is at least one,
/// the last is the final one when the file was closed and the only final one; the periodic
/// ones count up (`t`, ticks, overruns, receive totals and publisher drops never falling)
/// to it, and the last periodic one's samples used are short of the final one's by at most
/// one per edge per tick in between (a step reads each edge once).
pub fn check_loop_records(path: &Path) -> Vec<LoopStats> {
    let rec = Recording::read(path).unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
    let topics = rec.counts_by_topic().into_keys();
    let mut records = Vec::new();
    for topic in topics.filter(|t| t.ends_with("/loop_stats")) {
        for m in rec.messages_on(&topic) {
            match m.decode() {
                Ok(Decoded::LoopStats(l)) => records.push(*l),
                other => panic!("{}: {topic}: {other:?}", path.display()),
            }
        }
    }
    let who = path.display();
    assert!(!records.is_empty(), "{who}: no LoopStats");
    let (periodic, last) = match records.split_last() {
        Some((last, before)) if last.is_final => (before, Some(last)),
        _ => (&records[..], None),
    };
    assert_eq!(
        last.is_some(),
        rec.is_complete(),
        "{who}: a final LoopStats iff closed"
    );
    assert!(periodic.iter().all(|l| !l.is_final), "{who}: {records:?}");
    let counters = |l: &LoopStats| {
        [
            l.ticks,
            l.overruns,
            l.rx_delivered,
            l.rx_dropped_netem,
            l.rx_dropped_invalid,
        ]
        .into_iter()
        .chain([l.rx_dropped_stale, l.rx_dropped_queue, l.publish_dropped])
    };
    let ordered = |a: &LoopStats, b: &LoopStats| {
        a.t <= b.t && counters(a).zip(counters(b)).all(|(x, y)| x <= y)
    };
    let chain: Vec<&LoopStats> = periodic.iter().chain(last).collect();
    for w in chain.windows(2) {
        assert!(
            ordered(w[0], w[1]),
            "{who}: out of order: {:?} then {:?}",
            w[0],
            w[1]
        );
    }
    if let (Some(p), Some(f)) = (periodic.last(), last) {
        let edges = u64::from(f.edge_count);
        assert!(
            f.rx_delivered - p.rx_delivered <= edges * (f.ticks - p.ticks + 1),
            "{who}: {} samples used after the last periodic report, in {} ticks over {edges} \
             edges",
            f.rx_delivered - p.rx_delivered,
            f.ticks - p.ticks
        );
    }
    records
}

/// Nothing lost silently on one edge of an agent's report (`who` names it in the
/// message): every sample received was accepted or rejected with a reason, and every one
/// accepted reached the loop's inbox or is counted lost on the way (`queue_dropped`).
pub fn assert_edge_accounted(e: &runtime::process::EdgeReport, who: &str) {
    let rejected: u64 = e.rejected.values().sum();
    assert_eq!(
        e.received,
        e.accepted + rejected,
        "{who}: every sample counted: {e:?}"
    );
    assert_eq!(
        e.accepted,
        e.fates.offered + e.queue_dropped,
        "{who}: every accepted sample offered to the inbox or lost on the way: {e:?}"
    );
}

/// The final `LoopStats` record of node `node` in `rec` (scenario `scenario`).
pub fn final_loop_stats(rec: &Recording, scenario: &str, node: u32) -> LoopStats {
    rec.messages_on(&topics::loop_stats(scenario, node))
        .filter_map(|m| match m.decode() {
            Ok(Decoded::LoopStats(l)) if l.is_final => Some(*l),
            _ => None,
        })
        .last()
        .unwrap_or_else(|| panic!("node {node}: no final LoopStats"))
}

/// A JSON file.
pub fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("cannot parse {}: {e}", path.display()))
}

/// The Python interpreter with the reference MCAP readers: `$COOP_PYTHON`, else
/// `<repo>/.venv/bin/python`. `None` only when neither exists and `COOP_SKIP_PYTHON=1`;
/// otherwise a missing interpreter is a test failure saying how to make one.
pub fn python() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("COOP_PYTHON") {
        let p = PathBuf::from(p);
        assert!(p.is_file(), "COOP_PYTHON={} does not exist", p.display());
        return Some(p);
    }
    let venv = repo_root().join(".venv/bin/python");
    if venv.is_file() {
        return Some(venv);
    }
    if std::env::var("COOP_SKIP_PYTHON").is_ok_and(|v| v == "1") {
        eprintln!("COOP_SKIP_PYTHON=1: skipping the external MCAP reader");
        return None;
    }
    panic!(
        "no Python with the MCAP readers: run tests/py/setup_venv.sh (creates {}), or set \
         COOP_PYTHON, or COOP_SKIP_PYTHON=1 to skip the external reader",
        venv.display()
    );
}

/// Every `*.mcap` in `dir`, sorted.
pub fn mcap_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .expect("list the run directory")
        .map(|e| e.expect("dir entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    files.sort();
    files
}

/// Reads `files` with tests/py/read_mcap.py (every message decoded through its embedded
/// schema) and checks that its per-channel counts and completeness equal coop's reader's.
/// Returns the number of files checked (0 when the Python reader is skipped).
pub fn check_with_external_reader(files: &[PathBuf]) -> usize {
    let Some(py) = python() else {
        return 0;
    };
    let out = Command::new(py)
        .arg(repo_root().join("tests/py/read_mcap.py"))
        .args(files)
        .output()
        .expect("run read_mcap.py");
    assert!(
        out.status.success(),
        "read_mcap.py failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value =
        serde_json::from_slice(&out.stdout).expect("read_mcap.py prints JSON");
    for f in files {
        let ext = &report[f.to_str().expect("utf-8 path")];
        let ours = Recording::read(f).expect("coop reads its own file");
        let theirs: BTreeMap<String, u64> = ext["channels"]
            .as_object()
            .unwrap_or_else(|| panic!("no channels for {} in {report}", f.display()))
            .iter()
            .map(|(k, v)| (k.clone(), v.as_u64().expect("count")))
            .collect();
        assert_eq!(
            theirs,
            ours.counts_by_topic(),
            "{}: external vs coop reader",
            f.display()
        );
        assert_eq!(
            ext["complete"].as_bool(),
            Some(ours.is_complete()),
            "{}: completeness",
            f.display()
        );
        // The loop's own statistics as both readers decode them (the last per topic).
        let mut loops = serde_json::Map::new();
        let topics = ours.counts_by_topic().into_keys();
        for topic in topics.filter(|t| t.ends_with("/loop_stats")) {
            let last = ours.messages_on(&topic).filter_map(|m| match m.decode() {
                Ok(Decoded::LoopStats(l)) => Some(l),
                _ => None,
            });
            if let Some(l) = last.last() {
                let fields = serde_json::json!({
                    "is_final": l.is_final,
                    "ticks": l.ticks,
                    "overruns": l.overruns,
                    "allocations": l.allocations,
                });
                loops.insert(topic, fields);
            }
        }
        assert_eq!(
            ext["loop_stats"],
            serde_json::Value::Object(loops),
            "{}: LoopStats, external vs coop reader",
            f.display()
        );
    }
    files.len()
}

/// The leader's `--listen` endpoint, read from its command line.
pub fn leader_endpoint(dir: &RunDir) -> String {
    wait_for(
        "the leader process and its --listen endpoint",
        Duration::from_secs(20),
        || {
            pids_of_run(&dir.arg()).into_iter().find_map(|pid| {
                let args = cmdline(pid);
                if !args.first()?.ends_with("/leader") {
                    return None;
                }
                let i = args.iter().position(|a| a == "--listen")?;
                args.get(i + 1).cloned()
            })
        },
    )
}

/// No process of the run is left (the launcher has been reaped; its children must be gone
/// too). They get a few seconds to disappear from /proc after the launcher returns.
pub fn assert_nothing_left(dir: &RunDir) {
    let gone = (0..100).any(|_| {
        let empty = pids_of_run(&dir.arg()).is_empty();
        if !empty {
            std::thread::sleep(Duration::from_millis(50));
        }
        empty
    });
    assert!(
        gone,
        "processes still running after the launcher returned: {:?}",
        pids_of_run(&dir.arg())
    );
}

/// Every MCAP file of the run in `dir` is complete (summary and footer written) for both
/// the external reader and coop's.
pub fn assert_files_complete(dir: &RunDir, expected: usize) {
    let files = mcap_files(dir.path());
    assert_eq!(files.len(), expected, "{files:?}");
    for f in &files {
        let rec = Recording::read(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        assert!(rec.is_complete(), "{} is complete", f.display());
    }
    check_with_external_reader(&files);
}

/// `coop sim`'s result for `scenarios/<scenario>` with `overrides`, in-process: the
/// simulator run an acceptance test compares a real launch with.
pub fn simulate(
    scenario: &str,
    overrides: &[String],
    observer: &mut dyn common::sim::SimObserver,
) -> common::sim::SimReport {
    let s = common::scenario::Scenario::load(&scenario_path(scenario), overrides)
        .unwrap_or_else(|e| panic!("{e}"));
    common::sim::run_report(&s, observer).unwrap_or_else(|e| panic!("simulating {scenario}: {e}"))
}
