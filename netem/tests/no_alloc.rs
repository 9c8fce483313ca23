//! After construction, offer/poll/next_release never allocate (checked with a counting
//! allocator on the test's own thread).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use netem::{
    DelayCorrelation, EdgeConfig, EdgeId, Intermittent, JitterDist, Link, LossConfig,
    LossCorrelation, Netem, NetemConfig, OutageWindow, TopologySwitch,
};

struct Counting;

thread_local! {
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocs() -> u64 {
    ALLOCS.with(Cell::get)
}

fn every_stage() -> EdgeConfig {
    EdgeConfig {
        delay_ms: 20.0,
        jitter_ms: 10.0,
        jitter: JitterDist::Normal,
        delay_correlation: 0.0,
        delay_correlation_model: DelayCorrelation::Copula,
        loss: LossConfig::GilbertElliott {
            p_good_to_bad: 0.05,
            p_bad_to_good: 0.3,
            loss_good: 0.01,
            loss_bad: 0.5,
        },
        reorder: false,
        duplicate: 0.05,
        corrupt: 0.1,
        rate_msgs_per_s: Some(500.0),
        rate_bytes_per_s: Some(200_000.0),
        queue_limit: Some(8),
        outages: vec![OutageWindow {
            start_s: 1.0,
            end_s: 1.5,
        }],
        intermittent: Some(Intermittent {
            period_s: 0.7,
            up_s: 0.6,
            phase_s: 0.0,
        }),
    }
}

#[test]
fn link_hot_path_does_not_allocate() {
    let mut l: Link<[u8; 64]> = Link::new(&every_stage(), 3, 16).expect("valid");
    let before = allocs();
    let mut delivered = 0u64;
    for k in 0..20_000u32 {
        let now = f64::from(k) * 0.0005;
        let _ = l.offer(now, 64 + (k as usize % 512), [k as u8; 64]);
        while l.poll(now).is_some() {
            delivered += 1;
        }
        let _ = l.next_release();
    }
    assert_eq!(allocs() - before, 0);
    // Every stage was exercised.
    let s = l.stats();
    assert!(delivered > 0 && s.duplicated > 0);
    assert!(s.dropped.loss > 0 && s.dropped.outage > 0 && s.dropped.rate_limit > 0);
}

/// Every jitter distribution under each correlation form, every new loss model, and
/// corruption: none allocates per message.
#[test]
fn new_models_do_not_allocate() {
    let losses = [
        LossConfig::Bernoulli {
            p: 0.2,
            correlation: 0.5,
            correlation_model: LossCorrelation::Markov,
        },
        LossConfig::Bernoulli {
            p: 0.2,
            correlation: 0.5,
            correlation_model: LossCorrelation::Netem,
        },
        LossConfig::FourState {
            p13: 0.05,
            p31: Some(0.4),
            p32: Some(0.2),
            p23: Some(0.5),
            p14: Some(0.02),
        },
    ];
    let dists = [
        JitterDist::Uniform,
        JitterDist::Normal,
        JitterDist::Pareto,
        JitterDist::ParetoNormal,
    ];
    let corrs = [
        (0.0, DelayCorrelation::Copula),
        (0.7, DelayCorrelation::Copula),
        (0.7, DelayCorrelation::Netem),
    ];
    for (i, loss) in losses.iter().enumerate() {
        for dist in dists {
            for (rho, model) in corrs {
                let cfg = EdgeConfig {
                    // Small base delay, so the truncation at -delay_ms is exercised too.
                    delay_ms: 3.0,
                    jitter_ms: 5.0,
                    jitter: dist,
                    delay_correlation: rho,
                    delay_correlation_model: model,
                    loss: *loss,
                    corrupt: 0.1,
                    duplicate: 0.05,
                    reorder: true,
                    ..EdgeConfig::default()
                };
                let mut l: Link<[u8; 32]> = Link::new(&cfg, 11, 64).expect("valid");
                let before = allocs();
                let mut flipped = 0u32;
                for k in 0..5_000u32 {
                    let now = f64::from(k) * 0.001;
                    let _ = l.offer(now, 32, [k as u8; 32]);
                    while let Some(mut d) = l.poll(now) {
                        if let Some(flip) = d.corrupt {
                            flipped += u32::from(flip.apply(&mut d.item));
                        }
                    }
                }
                assert_eq!(
                    allocs() - before,
                    0,
                    "loss {i} {dist:?} rho {rho} {model:?}"
                );
                let s = l.stats();
                assert!(
                    s.dropped.loss > 0 && s.corrupted > 0 && flipped > 0,
                    "{s:?}"
                );
            }
        }
    }
}

#[test]
fn table_hot_path_does_not_allocate() {
    let (a, b) = (EdgeId::new(0, 1), EdgeId::new(1, 0));
    let cfg = NetemConfig {
        default: every_stage(),
        switches: vec![
            TopologySwitch {
                at_s: 2.0,
                edge: a,
                up: false,
            },
            TopologySwitch {
                at_s: 3.0,
                edge: a,
                up: true,
            },
        ],
        ..NetemConfig::default()
    };
    let mut net: Netem<u64> = Netem::new(&cfg, 3, 16, &[a, b]).expect("valid");
    let before = allocs();
    for k in 0..20_000u32 {
        let now = f64::from(k) * 0.0005;
        let _ = net.offer(a, now, 64, u64::from(k));
        let _ = net.offer(b, now, 64, u64::from(k));
        let _ = net.offer(EdgeId::new(5, 6), now, 64, 0);
        while net.poll(now).is_some() {}
        let _ = net.next_release();
    }
    assert_eq!(allocs() - before, 0);
    assert!(net.stats(a).expect("known").dropped.topology_down > 0);
}

#[test]
fn counter_sees_allocations() {
    let before = allocs();
    let v = std::hint::black_box(vec![1u8; 32]);
    assert_eq!(allocs() - before, 1);
    drop(v);
}
