//! Issue 11 (part 4) acceptance: `coop replay` runs every agent of a real launch again
//! off-line, on exactly the inputs its MCAP file recorded, and gets every control step
//! bit for bit; a changed input shows at the tick it entered. The launch is the 10 s ch5
//! run of [`super::netem_launch`] (an impaired edge, so the netem link's draws are
//! replayed too), checked by [`replays_bit_for_bit_and_detects_a_changed_input`].

use coop_tests::{coop_replay, RunDir};
use runtime::replay::{replay, ReplayInputs};
use std::path::Path;

/// `coop replay` of `dir` (a launch of `agents` agents lasting `duration_s`) finds every
/// step equal; changing one received sample of one agent makes the replay differ at the
/// tick that used it and not before; a simulator recording is refused as bad input.
pub(crate) fn replays_bit_for_bit_and_detects_a_changed_input(
    dir: &RunDir,
    agents: u32,
    duration_s: f64,
    sim_file: &Path,
) {
    for line in replayed_equal(dir.path(), &[], agents as usize) {
        // "<file>: node <i>: <steps> control steps replayed, ..."
        let steps: f64 = line
            .split(": ")
            .nth(2)
            .and_then(|s| s.split(' ').next())
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| panic!("no step count in {line:?}"));
        // At 1 ms, less the ticks a loaded machine skipped.
        assert!(steps >= 0.9 * duration_s * 1e3, "{line}");
    }

    // A changed input: one received sample of agent 1, in the middle of the run, moved by
    // 1e-6 rad. The step of that tick reads it (hold policy, an unimpaired edge), so the
    // replay must differ there, and only there first.
    let mut inputs = ReplayInputs::read(&dir.join("agent-1.mcap")).expect("agent-1 inputs");
    assert_eq!(replay(&inputs).expect("replay").difference, None);
    let (k, a) = inputs
        .ticks
        .iter()
        .enumerate()
        .skip(inputs.ticks.len() / 2)
        .find_map(|(k, t)| (!t.arrivals.is_empty()).then(|| (k, t.arrivals.len() - 1)))
        .expect("a tick with an arrival in the second half");
    let changed = &mut inputs.ticks[k].arrivals[a];
    // The last arrival of its sender in that tick is the one the step reads.
    changed.sample.x[0][0] += 1e-6;
    let index = inputs.ticks[k].index;
    let outcome = replay(&inputs).expect("replay of the changed inputs");
    let d = outcome
        .difference
        .expect("the changed input must make the replay differ");
    eprintln!("changed input at tick {index}: replay differs at {d:?}");
    assert_eq!(
        d.index, index,
        "differs at {d:?}, the input entered at {index}"
    );
    assert_eq!(outcome.steps, k + 1);

    // A file (named otherwise than its node's) given with another node's --node is not
    // passed over in silence, and a run in which nothing was replayed is not a success.
    let bytes = std::fs::read(dir.join("agent-1.mcap")).expect("read agent-1.mcap");
    let cut = dir.join("renamed.mcap");
    std::fs::write(&cut, &bytes).expect("write the copy");
    let (status, _, err) = coop_replay(&cut, &["--node", "2"]);
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(
        err.contains("skipped, it records node 1, not --node 2"),
        "{err}"
    );
    // A file cut in half (its process killed) is replayed over the steps it holds and
    // said to be incomplete; one cut before its first step checks nothing and is refused.
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).expect("write the cut file");
    let (status, out, err) = coop_replay(&cut, &[]);
    assert!(status.success(), "{out}{err}");
    assert!(
        out.contains("INCOMPLETE (not closed") && out.contains("bit for bit"),
        "{out}"
    );
    std::fs::write(&cut, &bytes[..bytes.len().min(4096)]).expect("write the cut file");
    let (status, out, err) = coop_replay(&cut, &[]);
    assert_eq!(status.code(), Some(2), "{out}{err}");
    std::fs::remove_file(&cut).expect("remove the cut file");

    // A simulator's file has no loop inputs: refused, saying why.
    let (status, _, err) = coop_replay(sim_file, &[]);
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(
        err.contains("only agents have loop inputs to replay"),
        "{err}"
    );
}

/// `coop replay inputs extra` succeeds with `files` files replayed, each equal to its
/// recording bit for bit: their lines.
pub(crate) fn replayed_equal(inputs: &Path, extra: &[&str], files: usize) -> Vec<String> {
    let (status, stdout, stderr) = coop_replay(inputs, extra);
    assert!(status.success(), "coop replay failed:\n{stdout}{stderr}");
    let equal: Vec<String> = stdout
        .lines()
        .filter(|l| l.contains("every one equal to the recording bit for bit"))
        .map(str::to_owned)
        .collect();
    assert_eq!(equal.len(), files, "one line per file:\n{stdout}{stderr}");
    equal
}
