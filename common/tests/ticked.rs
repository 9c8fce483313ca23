//! An agent's periods ([`common::node::ticked::TickedFollower`]) when its loop skips
//! ticks: the step after the gap runs the plant over the skipped periods from where it
//! is, and stamps what it publishes with the plant's time, not the skipped periods
//! ahead; its telemetry stays the tick's, and its tracking error compares the plant and
//! the reference at one instant.

use crate::support::load;
use common::node::ticked::TickedFollower;
use common::wire::check_time;

#[test]
fn a_step_after_skipped_ticks_runs_the_plant_from_where_it_is() {
    let s = load("ch5_manipulators.toml", &[]).unwrap();
    let dt = s.spec.time.control_dt_s;
    let mut f = TickedFollower::new(&s, 1).unwrap();
    let mut steps = Vec::new();
    // Ticks 0, 1, 2, then 1.5 s lost (1500 ticks skipped), then 1503 and 1504.
    for index in [0u64, 1, 2, 1503, 1504] {
        let now_s = index as f64 * dt;
        f.read(now_s, |_| true, &mut |_| {});
        // The tracking error compares the plant where it is (the end of the last executed
        // period) with the reference at that time, stepped there period by period.
        let plant = *f.follower().published();
        let mut reference = s.build_leader();
        reference.advance_periods((plant.t / dt).round() as u64, dt);
        let want = plant.x[0][0] - reference.sample().x[0][0];
        f.step(index, now_s, |tel| {
            steps.push(tel.t);
            assert_eq!(tel.tracking[0], want, "tick {index}");
        })
        .unwrap();
        let published = f.follower().published();
        assert!(
            (published.t - (index + 1) as f64 * dt).abs() < 1e-12,
            "tick {index}: published t = {} s",
            published.t
        );
        // What the neighbours check it against: believable at its arrival.
        let seq = published.seq;
        assert_eq!(
            check_time(published.t, seq, now_s + dt, dt),
            Ok(()),
            "tick {index}"
        );
    }
    // Each step is the tick's in the telemetry (what `coop replay` and `coop analyze`
    // key the records by); the plant of tick 1503 ran from 3 dt, where tick 2's ended,
    // to 1504 dt, as the published time above says.
    let want = [0.0, dt, 2.0 * dt, 1503.0 * dt, 1504.0 * dt];
    for (got, want) in steps.iter().zip(want) {
        assert!((got - want).abs() < 1e-12, "{steps:?}");
    }
}

/// A restarted agent that joins at period k publishes, before its first step, its initial
/// state timed and numbered there, so that its neighbours believe it (numbered 0 and timed
/// 0 it would be stale, and refused as implausible past the first second); its steps go
/// on from there.
#[test]
fn a_follower_joining_a_run_under_way_is_believed_from_its_first_sample() {
    let s = load("ch5_manipulators.toml", &[]).unwrap();
    let dt = s.spec.time.control_dt_s;
    let mut f = TickedFollower::new(&s, 2).unwrap();
    let k = 5000;
    f.join_at(k);
    let first = *f.follower().published();
    assert_eq!((first.seq, first.t), (k, k as f64 * dt));
    assert_eq!(check_time(first.t, first.seq, first.t + dt, dt), Ok(()));
    f.read(first.t, |_| true, &mut |_| {});
    f.step(k, first.t, |_| {}).unwrap();
    let next = f.follower().published();
    assert_eq!(next.seq, k + 1);
    assert!((next.t - (k + 1) as f64 * dt).abs() < 1e-9, "{}", next.t);
}

/// A loop whose last ticks were skipped (an overrun near the horizon) still ends with the
/// plant at the horizon: the first tick past it executes the run's last period, whose step
/// covers the skipped ones, and only then is the run complete. On time, the tick at the
/// horizon finds the run complete at once.
#[test]
fn skipped_last_ticks_are_caught_up_before_the_run_ends() {
    let s = load("ch5_manipulators.toml", &["time.duration_s=0.01"]).unwrap();
    let dt = s.spec.time.control_dt_s;
    let steps = s.steps();
    assert_eq!(steps, 10);
    let mut f = TickedFollower::new(&s, 1).unwrap();
    let mut stepped = Vec::new();
    // Ticks 0 to 6 on time, then 7, 8 and 9 skipped: the next tick is 10, the horizon's.
    for tick in [0u64, 1, 2, 3, 4, 5, 6, 10, 11] {
        let Some(period) = f.period_at(tick, steps) else {
            break;
        };
        let now_s = tick as f64 * dt;
        f.read(now_s, |_| true, &mut |_| {});
        f.step(period, now_s, |tel| stepped.push(tel.t)).unwrap();
    }
    assert_eq!(stepped.len(), 8, "{stepped:?}");
    assert!((stepped[7] - 9.0 * dt).abs() < 1e-12, "{stepped:?}");
    assert!((f.plant_time() - steps as f64 * dt).abs() < 1e-12);
    let last = f.follower().published();
    assert!((last.t - 0.01).abs() < 1e-12, "published t = {}", last.t);
    assert_eq!(f.period_at(11, steps), None);
    // On time: period 9 is the last step, and tick 10 ends the run.
    let mut g = TickedFollower::new(&s, 1).unwrap();
    for tick in 0..steps {
        assert_eq!(g.period_at(tick, steps), Some(tick));
        g.step(tick, tick as f64 * dt, |_| {}).unwrap();
    }
    assert_eq!(g.period_at(steps, steps), None);
}
