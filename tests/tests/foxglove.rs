//! Issue 11 (part 3) acceptance: `coop launch --foxglove` serves a real run over the
//! Foxglove WebSocket protocol, and a client that is not coop's (`tests/py/foxglove_client.py`:
//! its own WebSocket framing, `mcap_ros2`'s decoder) subscribes to a state, a control and
//! a statistics channel and decodes them through the schemas the server advertised; the
//! shipped layout names only channels the server advertises.

use coop_tests::{coop_launch, python, repo_root, serial, RunDir};
use std::process::Command;
use std::time::Duration;

const NAME: &str = "ch5_manipulators";

#[test]
fn a_foxglove_client_decodes_the_live_run_through_the_advertised_schemas() {
    let Some(py) = python() else {
        return;
    };
    let _serial = serial();
    let dir = RunDir::new("foxglove");
    // A free port: bound, read and released (the launcher binds it a moment later).
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port();
    let addr = format!("127.0.0.1:{port}");
    let launch = coop_launch(
        "ch5_manipulators.toml",
        6.0,
        &dir,
        &["--foxglove", &addr, "--status-interval", "0"],
    );
    let topic = |node: u32, leaf: &str| format!("coop/{NAME}/{node}/{leaf}");
    let (state, control, stats) = (topic(2, "state"), topic(2, "control"), topic(0, "stats"));
    let client = Command::new(py)
        .arg(repo_root().join("tests/py/foxglove_client.py"))
        .arg(format!("ws://{addr}"))
        .arg("3")
        .args([&state, &control, &stats])
        .arg("--layout")
        .arg(repo_root().join("docs/foxglove/ch5_manipulators.layout.json"))
        .output()
        .expect("run foxglove_client.py");
    let out = launch.wait(Duration::from_secs(90));
    assert!(out.status.success(), "coop launch failed:\n{}", out.text());
    let stderr = String::from_utf8_lossy(&client.stderr);
    assert!(
        client.status.success(),
        "foxglove_client.py failed: {stderr}"
    );
    let report: serde_json::Value =
        serde_json::from_slice(&client.stdout).expect("foxglove_client.py prints JSON");

    // Every node's state and stats, every agent's control steps, advertised.
    let advertised: Vec<&str> = report["advertised"]
        .as_array()
        .expect("advertised[]")
        .iter()
        .map(|t| t.as_str().expect("topic"))
        .collect();
    assert_eq!(advertised.len(), 6 + 5 + 6, "{advertised:?}");
    for t in report["layout_topics"].as_array().expect("layout_topics[]") {
        let t = t.as_str().expect("topic");
        assert!(advertised.contains(&t), "the layout names {t}, not served");
    }

    // Decoded through the advertised schemas: what the fields must hold.
    let messages = &report["messages"];
    let states = messages[&state].as_array().expect("states");
    assert_eq!(states.len(), 3, "{report}");
    for s in states {
        assert_eq!(s["node"], 2);
        assert_eq!(s["dim"], 2);
        let x = s["x"].as_array().expect("x[]");
        assert_eq!(x.len(), 6, "q, q', q'' of two joints: {s}");
        assert!(
            x.iter().all(|v| v.as_f64().is_some_and(f64::is_finite)),
            "{s}"
        );
    }
    let t: Vec<f64> = states.iter().map(|s| s["t"].as_f64().unwrap()).collect();
    assert!(
        t.windows(2).all(|w| w[1] > w[0]),
        "states in time order: {t:?}"
    );
    for c in messages[&control].as_array().expect("control steps") {
        assert_eq!(c["node"], 2);
        for field in ["u", "e", "tracking"] {
            let v = c[field].as_array().expect(field);
            assert_eq!(v.len(), 2, "{field} of {c}");
            assert!(
                v.iter().all(|x| x.as_f64().is_some_and(f64::is_finite)),
                "{c}"
            );
        }
    }
    let live = messages[&stats].as_array().expect("stats");
    assert_eq!(live.len(), 3);
    assert!(live
        .iter()
        .all(|s| s["node"] == 0 && s["loop_stats"]["ticks_run"].is_u64()));
    // The launcher says what the bridge did.
    assert!(
        out.stdout.contains("Foxglove live forwarded") && out.stdout.contains("0 refused"),
        "{}",
        out.text()
    );
}
