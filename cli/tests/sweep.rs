//! `coop sweep` as a user runs it, on a short ch5: the table, `sweep.csv`, `sweep.json`
//! (points x reps, derived seeds, verdicts by the stated rule), the PNG plots, byte-for-byte
//! repeatability whatever `--jobs`, a simulator divergence, and bad input (exit 2).

use crate::support::{coop, json, ok, scenario, tmp_dir};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Output;

fn ch5() -> PathBuf {
    scenario("ch5_manipulators.toml")
}

fn tmp(name: &str) -> PathBuf {
    tmp_dir("sweep", name)
}

/// The 2 delays x 2 losses grid of ch5 over 2 s, 2 reps, into `out`, with `extra` flags.
fn sweep(out: &Path, extra: &[&str]) -> Output {
    coop()
        .arg("sweep")
        .arg(ch5())
        .args(["--set", "time.duration_s=2"])
        .args(["--set", "netem.default.loss.model=bernoulli"])
        .args(["--grid", "netem.default.delay_ms=0,20"])
        .args(["--grid", "netem.default.loss.p=0,0.3"])
        .args(["--reps", "2"])
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

/// Width and height from a PNG's IHDR chunk, after checking the signature.
fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        bytes.len() > 1000,
        "{}: {} bytes",
        path.display(),
        bytes.len()
    );
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", path.display());
    assert_eq!(&bytes[12..16], b"IHDR", "{}", path.display());
    let be = |i: usize| u32::from_be_bytes(bytes[i..i + 4].try_into().unwrap());
    (be(16), be(20))
}

/// `verdict` as the rule of `coop sweep --help` gives it for one rep's figures.
fn rule(rep: &Value, thresholds: &Value) -> &'static str {
    if !rep["stopped"].is_null() {
        return "diverged";
    }
    let m = &rep["metrics"];
    let (rms, max) = (
        m["tracking_rms_tail"].as_f64().unwrap(),
        m["tracking_max_tail"].as_f64().unwrap(),
    );
    if max > thresholds["diverged_above"].as_f64().unwrap() {
        "diverged"
    } else if rms < thresholds["converged_below"].as_f64().unwrap() {
        "converged"
    } else {
        "bounded"
    }
}

/// The worst verdict of a point's reps, by the rule.
fn point_rule(p: &Value) -> &'static str {
    let order = ["converged", "bounded", "diverged"];
    p["reps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| rule(r, &p["thresholds"]))
        .max_by_key(|v| order.iter().position(|o| o == v))
        .unwrap()
}

#[test]
fn a_small_grid_gives_table_csv_json_and_plots_that_repeat_byte_for_byte() {
    let a = tmp("a");
    let stdout = ok(sweep(&a, &["--jobs", "2"]));

    // The table: a header, then one row per point with its grid values and a verdict.
    let lines: Vec<&str> = stdout.lines().collect();
    let header = lines
        .iter()
        .position(|l| l.trim_start().starts_with("point"))
        .unwrap_or_else(|| panic!("no table header in\n{stdout}"));
    assert!(lines[header].contains("netem.default.delay_ms"), "{stdout}");
    assert!(lines[header].contains("tracking_rms_tail"), "{stdout}");
    let rows = &lines[header + 1..header + 5];
    for (i, (delay, loss)) in [("0", "0"), ("0", "0.3"), ("20", "0"), ("20", "0.3")]
        .iter()
        .enumerate()
    {
        let cells: Vec<&str> = rows[i].split_whitespace().collect();
        assert_eq!(&cells[..3], &[&*i.to_string(), *delay, *loss], "{stdout}");
        assert!(
            ["converged", "bounded", "diverged"].contains(&cells[3]),
            "{stdout}"
        );
    }
    assert!(stdout.contains("points/min"), "{stdout}");

    // sweep.csv: the same rows, with mean, min and max of every figure.
    let csv = std::fs::read_to_string(a.join("sweep.csv")).unwrap();
    let csv: Vec<Vec<&str>> = csv.lines().map(|l| l.split(',').collect()).collect();
    assert_eq!(csv.len(), 5, "header + 4 points: {csv:?}");
    let col = |name: &str| {
        csv[0]
            .iter()
            .position(|c| *c == name)
            .unwrap_or_else(|| panic!("no column {name} in {:?}", csv[0]))
    };
    for row in &csv[1..] {
        assert_eq!(row.len(), csv[0].len());
        assert_eq!(row[col("reps")], "2");
        let (mean, min, max) = (
            row[col("tracking_rms_tail_mean")].parse::<f64>().unwrap(),
            row[col("tracking_rms_tail_min")].parse::<f64>().unwrap(),
            row[col("tracking_rms_tail_max")].parse::<f64>().unwrap(),
        );
        assert!(min <= mean && mean <= max && min > 0.0, "{row:?}");
        assert!(min < max, "two reps with different seeds differ: {row:?}");
    }
    let dropped = |point: usize| {
        csv[point + 1][col("dropped_fraction_mean")]
            .parse::<f64>()
            .unwrap()
    };
    assert_eq!(dropped(0), 0.0);
    assert!((dropped(1) - 0.3).abs() < 0.03, "{}", dropped(1));

    // sweep.json: 4 points x 2 reps, seeds, the rule's verdicts.
    let v = json(&a.join("sweep.json"));
    assert_eq!(v["scenario"], "ch5_manipulators");
    assert_eq!(v["reps"], 2);
    assert_eq!(v["grid"][0]["key"], "netem.default.delay_ms");
    assert_eq!(v["grid"][1]["values"], serde_json::json!([0, 0.3]));
    assert!(v["verdict_rule"].as_str().unwrap().contains("converged"));
    let points = v["points"].as_array().unwrap();
    assert_eq!(points.len(), 4);
    for (i, p) in points.iter().enumerate() {
        assert_eq!(p["index"], i);
        assert_eq!(p["params"]["netem.default.delay_ms"], [0, 0, 20, 20][i]);
        let reps = p["reps"].as_array().unwrap();
        assert_eq!(reps.len(), 2);
        assert_eq!(reps[0]["seed"], 1, "rep 0 runs the scenario's seed");
        assert_ne!(reps[1]["seed"], 1);
        assert_eq!(p["verdict"], point_rule(p), "{p}");
        let spread = &p["metrics"]["tracking_rms_tail"];
        assert_eq!(spread["reps"], 2);
        for r in reps {
            assert_eq!(r["verdict"], rule(r, &p["thresholds"]), "{r}");
            assert!(r["metrics"]["u_max"].as_f64().unwrap() > 0.0);
        }
    }
    let rms = |p: usize| {
        points[p]["metrics"]["tracking_rms_tail"]["mean"]
            .as_f64()
            .unwrap()
    };
    assert!(rms(2) > rms(0), "20 ms of delay tracks worse than none");
    // Every point runs the same seeds (its base seed is the scenario's), so differences
    // between points come from the parameters, not from the draws.
    assert_eq!(points[0]["reps"][1]["seed"], points[3]["reps"][1]["seed"]);

    // Plots: every figure against every parameter, real PNGs.
    for metric in [
        "tracking_rms_tail",
        "tracking_max_tail",
        "u_max",
        "dropped_fraction",
    ] {
        for param in ["netem.default.delay_ms", "netem.default.loss.p"] {
            let (w, h) = png_size(&a.join(format!("{metric}_vs_{param}.png")));
            assert!(
                (600..=4000).contains(&w) && (200..=4000).contains(&h),
                "{w}x{h}"
            );
        }
    }

    // Byte for byte: again with 2 jobs, and with 1.
    let b = tmp("b");
    ok(sweep(&b, &["--jobs", "2"]));
    let c = tmp("c");
    ok(sweep(&c, &["--jobs", "1"]));
    let json = |d: &Path| std::fs::read(d.join("sweep.json")).unwrap();
    assert!(json(&a) == json(&b), "the same sweep twice differs");
    assert!(json(&a) == json(&c), "--jobs 1 and --jobs 2 differ");
    let csv = |d: &Path| std::fs::read(d.join("sweep.csv")).unwrap();
    assert!(csv(&a) == csv(&c), "sweep.csv differs with --jobs");
}

/// Rep 0 of a point is the run `coop sim` gives with the point's overrides.
#[test]
fn rep_zero_is_the_coop_sim_run_of_the_point() {
    let out = tmp("sim");
    ok(sweep(&out, &[]));
    let v = json(&out.join("sweep.json"));
    let sim_json = out.join("sim.json");
    ok(coop()
        .arg("sim")
        .arg(ch5())
        .args(["--set", "time.duration_s=2"])
        .args(["--set", "netem.default.loss.model=bernoulli"])
        .args(["--set", "netem.default.delay_ms=20"])
        .args(["--set", "netem.default.loss.p=0.3"])
        .arg("--summary-json")
        .arg(&sim_json)
        .output()
        .unwrap());
    let sim = json(&sim_json);
    let worst = sim["agents"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["tracking_error_rms_tail"].as_f64().unwrap())
        .fold(0.0, f64::max);
    let rep0 = &v["points"][3]["reps"][0]["metrics"]["tracking_rms_tail"];
    assert_eq!(rep0.as_f64(), Some(worst));
}

/// A threshold between the points' errors splits them into converged and bounded; a step
/// too coarse for the arms makes the simulator stop, which is "diverged" with where.
#[test]
fn verdicts_follow_the_thresholds_and_a_divergence_is_reported() {
    let out = tmp("verdicts");
    let stdout = ok(coop()
        .arg("sweep")
        .arg(ch5())
        .args(["--set", "time.duration_s=2"])
        .args(["--grid", "controller.ip_filter=true,false"])
        .args(["--grid", "time.control_dt_s=0.001,0.05"])
        .args(["--converged-below", "0.3", "--diverged-above", "5"])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap());
    let v = json(&out.join("sweep.json"));
    let p = v["points"].as_array().unwrap();
    assert_eq!(p.len(), 4);
    for q in p {
        assert_eq!(q["thresholds"]["converged_below"], 0.3);
        assert_eq!(q["verdict"], point_rule(q), "{q}");
    }
    // At 1 ms the tail RMS over 2 s is 0.16 with the IP filter and 0.60 without.
    assert_eq!(p[0]["verdict"], "converged", "{stdout}");
    assert_eq!(p[2]["verdict"], "bounded", "{stdout}");
    for q in [&p[1], &p[3]] {
        assert_eq!(q["verdict"], "diverged", "{stdout}");
        assert_eq!(q["reps_stopped"], 1);
        let stopped = &q["reps"][0]["stopped"];
        assert!(stopped["t_s"].as_f64().unwrap() < 2.0, "{stopped}");
        assert!(q["reps"][0]["metrics"].is_null());
    }
    // A categorical parameter still gets its figure.
    let (w, _) = png_size(&out.join("tracking_rms_tail_vs_controller.ip_filter.png"));
    assert!(w >= 600);
}

/// Runs `coop sweep` on ch5 with `args` and returns (exit code, stderr).
fn refused(args: &[&str]) -> (Option<i32>, String) {
    let out = coop()
        .arg("sweep")
        .arg(ch5())
        .args(["--set", "time.duration_s=0.1"])
        .args(args)
        .arg("--out")
        .arg(tmp("refused"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!err.contains("panicked"), "{err}");
    (out.status.code(), err)
}

#[test]
fn bad_grids_are_refused_with_exit_2_naming_the_key_or_value() {
    for (args, what) in [
        (&["--grid", "netem.default.dely_ms=0,10"][..], "dely_ms"),
        (
            &["--grid", "controller.ip_filtr=true,false"][..],
            "ip_filtr",
        ),
        (&["--grid", "netem.default.delay_ms=0,abc"][..], "\"abc\""),
        (&["--grid", "netem.default.delay_ms="][..], "empty grid"),
        (&["--grid", "netem.default.delay_ms"][..], "KEY=V1,V2"),
        (&["--grid", "netem.default.delay_ms=0,,5"][..], "empty"),
        (
            &["--grid", "seed=1,2", "--grid", "seed=3"][..],
            "swept twice",
        ),
        (
            &["--grid", "time.duration_s=1,2"][..],
            "--set time.duration_s",
        ),
        (
            &["--grid", "seed=1", "--converged-below=-1"][..],
            "--converged-below",
        ),
        (
            &["--grid", "seed=1", "--converged-below=20"][..],
            "must be below",
        ),
        (&[][..], "--grid"),
    ] {
        let (code, err) = refused(args);
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(err.contains(what), "{args:?} should name {what}: {err}");
    }
}
