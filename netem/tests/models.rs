//! Statistical acceptance of the tc-netem models: jitter distributions, correlated delay
//! (Gaussian copula and netem's approximation), correlated Bernoulli and 4-state loss,
//! corruption; plus their configuration.
//!
//! Every check is deterministic (fixed seeds) and its tolerance is a multiple of the
//! standard error of the statistic at the stated sample count, written next to it, so a
//! wrong formula (e.g. an uncapped Pareto, a correlation of ρ instead of (6/π)·asin(ρ/2),
//! a 4-state chain with the kernel's old state mix-up) fails. Tolerances are 5 standard
//! errors unless said otherwise. Reference values come from closed forms or from tc's
//! definitions re-derived here (with libm's erfc), not from the crate's own quantiles.

use std::f64::consts::{PI, SQRT_2};

use netem::{
    DelayCorrelation, EdgeConfig, JitterDist, Link, LossConfig, LossCorrelation, NetemConfig,
    Verdict,
};

const Z: f64 = 5.0;
/// Asymptotic Kolmogorov-Smirnov critical value `c(α)` at α = 0.001: `D_n < c/√n`.
const KS_C: f64 = 1.95;

// ---------------------------------------------------------------------------------------
// Reference definitions (independent of the crate's code).

fn phi(x: f64) -> f64 {
    0.5 * libm::erfc(-x / SQRT_2)
}

fn phi_density(x: f64) -> f64 {
    (-0.5 * x * x).exp() / (2.0 * PI).sqrt()
}

/// Φ⁻¹ by bisection on libm's erfc (slow, simple, independent of the crate's Acklam).
fn phi_inv(p: f64) -> f64 {
    let (mut a, mut b) = (-40.0f64, 40.0f64);
    for _ in 0..200 {
        let m = 0.5 * (a + b);
        if phi(m) < p {
            a = m;
        } else {
            b = m;
        }
    }
    0.5 * (a + b)
}

/// tc's pareto table (iproute2 netem/pareto.c): `(u^(-1/3) - 1.5)·4/3`, u = 1 - p, capped at
/// 32767/8192 (signed 16 bits at NETEM_DIST_SCALE = 8192).
const CAP: f64 = 32767.0 / 8192.0;
fn pareto_q(p: f64) -> f64 {
    (((1.0 - p).powf(-1.0 / 3.0) - 1.5) * 4.0 / 3.0).min(CAP)
}
/// tc's paretonormal table (netem/paretonormal.c): (normal + 3·pareto)/4 at the same index.
fn paretonormal_q(p: f64) -> f64 {
    0.25 * phi_inv(p).clamp(-4.0, 4.0) + 0.75 * pareto_q(p)
}

/// `∫₀¹ g(p) dp` by the midpoint rule on `n` points (the quantiles here are bounded).
fn integrate(n: usize, g: impl Fn(f64) -> f64) -> f64 {
    (0..n).map(|i| g((i as f64 + 0.5) / n as f64)).sum::<f64>() / n as f64
}

// ---------------------------------------------------------------------------------------
// Sampling helpers.

const BASE_MS: f64 = 1000.0;
const SIGMA_MS: f64 = 10.0;

/// `n` jitter offsets in units of `jitter_ms`, from a link whose base delay (100 σ) is far
/// above every distribution's lower bound, so no truncation at `-delay_ms` happens.
fn offsets(dist: JitterDist, rho: f64, model: DelayCorrelation, n: usize, seed: u64) -> Vec<f64> {
    let cfg = EdgeConfig {
        delay_ms: BASE_MS,
        jitter_ms: SIGMA_MS,
        jitter: dist,
        delay_correlation: rho,
        delay_correlation_model: model,
        reorder: true,
        ..EdgeConfig::default()
    };
    let mut l: Link<()> = Link::new(&cfg, seed, 4).expect("valid");
    (0..n)
        .map(|k| {
            let now = k as f64 * 2.0;
            let Verdict::Queued { release_s } = l.offer(now, 8, ()) else {
                panic!("dropped on a loss-free link");
            };
            while l.poll(release_s).is_some() {}
            ((release_s - now) * 1000.0 - BASE_MS) / SIGMA_MS
        })
        .collect()
}

struct Moments {
    mean: f64,
    var: f64,
    /// Standard error of the sample variance, `√((m4 - s⁴)/n)` (i.i.d. samples).
    var_se: f64,
}

fn moments(x: &[f64]) -> Moments {
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    let m4 = x.iter().map(|v| (v - mean).powi(4)).sum::<f64>() / n;
    Moments {
        mean,
        var,
        var_se: ((m4 - var * var) / n).sqrt(),
    }
}

/// Empirical CDF at `y` of sorted samples.
fn ecdf(sorted: &[f64], y: f64) -> f64 {
    sorted.partition_point(|&v| v <= y) as f64 / sorted.len() as f64
}

/// `sup_k |F_n(Q(p_k)) - p_k|` over `p_k = k/1000` with `Q(p_k) < cap`: a Kolmogorov-Smirnov
/// distance restricted to a grid (so it is <= the full one and the KS bound applies).
fn ks_on_grid(sorted: &[f64], q: impl Fn(f64) -> f64, cap: f64) -> f64 {
    (1..1000)
        .map(|k| f64::from(k) / 1000.0)
        .filter(|&p| q(p) < cap)
        .map(|p| (ecdf(sorted, q(p)) - p).abs())
        .fold(0.0, f64::max)
}

fn sorted(mut x: Vec<f64>) -> Vec<f64> {
    x.sort_by(f64::total_cmp);
    x
}

/// Lag-1 Pearson autocorrelation.
fn lag1(x: &[f64]) -> f64 {
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>();
    let cov: f64 = x.windows(2).map(|w| (w[0] - mean) * (w[1] - mean)).sum();
    cov / var
}

/// Ranks (0..n) of the samples, as f64 (ties do not occur with continuous draws).
fn ranks(x: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..x.len()).collect();
    idx.sort_by(|&a, &b| x[a].total_cmp(&x[b]));
    let mut r = vec![0.0; x.len()];
    for (rank, &i) in idx.iter().enumerate() {
        r[i] = rank as f64;
    }
    r
}

// ---------------------------------------------------------------------------------------
// Delay distributions, independent draws. n = 200 000 each:
// mean: SE = sd/√n; variance: SE = √((m4 - s⁴)/n); quantile p: the empirical CDF at the
// closed-form quantile has SE √(p(1-p)/n) (0.0011 at the median); grid KS: 1.95/√n = 0.0044.

const N_DIST: usize = 200_000;
const PROBES: [f64; 7] = [0.01, 0.1, 0.25, 0.5, 0.75, 0.9, 0.99];

fn check_distribution(
    name: &str,
    x: Vec<f64>,
    mean: f64,
    var: f64,
    q: impl Fn(f64) -> f64,
    cap: f64,
) {
    let n = x.len() as f64;
    let m = moments(&x);
    let mean_tol = Z * (var / n).sqrt();
    println!(
        "{name}: mean {:.5} (want {mean:.5} ± {mean_tol:.5}), var {:.5} (want {var:.5} ± {:.5})",
        m.mean,
        m.var,
        Z * m.var_se
    );
    assert!((m.mean - mean).abs() < mean_tol, "{name}: mean {}", m.mean);
    assert!((m.var - var).abs() < Z * m.var_se, "{name}: var {}", m.var);
    let s = sorted(x);
    for p in PROBES {
        let y = q(p);
        if y >= cap {
            continue;
        }
        let f = ecdf(&s, y);
        let tol = Z * (p * (1.0 - p) / n).sqrt();
        assert!((f - p).abs() < tol, "{name}: F_n(Q({p})) = {f}, tol {tol}");
    }
    let ks = ks_on_grid(&s, &q, cap);
    println!("{name}: grid KS {ks:.5} (bound {:.5})", KS_C / n.sqrt());
    assert!(ks < KS_C / n.sqrt(), "{name}: KS {ks}");
}

#[test]
fn uniform_jitter_matches_its_closed_form() {
    // Offset uniform on [-1, 1]: mean 0, variance 1/3, Q(p) = 2p - 1.
    let x = offsets(
        JitterDist::Uniform,
        0.0,
        DelayCorrelation::Copula,
        N_DIST,
        1,
    );
    check_distribution(
        "uniform",
        x,
        0.0,
        1.0 / 3.0,
        |p| 2.0 * p - 1.0,
        f64::INFINITY,
    );
}

#[test]
fn normal_jitter_matches_the_normal_truncated_at_four_sigma() {
    // Truncated to ±4: variance 1 - 2·4·φ(4)/(2Φ(4) - 1) = 0.998 93.
    let a = 4.0;
    let mass = 2.0 * phi(a) - 1.0;
    let var = 1.0 - 2.0 * a * phi_density(a) / mass;
    let q = |p: f64| phi_inv(phi(-a) + p * mass);
    let x = offsets(JitterDist::Normal, 0.0, DelayCorrelation::Copula, N_DIST, 2);
    check_distribution("normal", x, 0.0, var, q, f64::INFINITY);
}

#[test]
fn pareto_jitter_matches_tcs_table_definition() {
    // Y = 4/3 (min(X, x_c) - 3/2), X Pareto(shape 3, scale 1), x_c = 3/2 + 3/4·CAP:
    // E[min(X, x_c)] = 3/2 - x_c^-2 / 2, E[min(X, x_c)²] = 3 - 2/x_c.
    let xc = 1.5 + 0.75 * CAP;
    let m1 = 1.5 - 0.5 / (xc * xc);
    let m2 = 3.0 - 2.0 / xc;
    let mean = 4.0 / 3.0 * (m1 - 1.5);
    let var = 16.0 / 9.0 * (m2 - m1 * m1);
    // Written out: mean -0.032 92, sd 0.820 89 (not the 2/√3 of the uncapped law).
    assert!((mean + 0.032_92).abs() < 1e-4 && (var.sqrt() - 0.820_9).abs() < 1e-3);
    let x = offsets(JitterDist::Pareto, 0.0, DelayCorrelation::Copula, N_DIST, 3);
    // The cap is an atom of mass x_c^-3 = 1.097 %; binomial SE √(q(1-q)/n) = 0.000 23.
    let at_cap = x.iter().filter(|&&y| (y - CAP).abs() < 1e-6).count() as f64 / x.len() as f64;
    let atom = xc.powi(-3);
    assert!(
        (at_cap - atom).abs() < Z * (atom * (1.0 - atom) / x.len() as f64).sqrt(),
        "mass at the cap {at_cap} vs {atom}"
    );
    assert!(x
        .iter()
        .all(|&y| (-2.0 / 3.0 - 1e-9..=CAP + 1e-9).contains(&y)));
    check_distribution("pareto", x, mean, var, pareto_q, CAP - 1e-9);
}

#[test]
fn paretonormal_jitter_matches_tcs_table_definition() {
    // Mean: 0.25·E[clamped Z] (= 0) + 0.75·E[pareto]; variance by quadrature of the
    // quantile (20 000 midpoints of a bounded, monotone function: error < 1e-4).
    let mean = integrate(20_000, paretonormal_q);
    let var = integrate(20_000, |p| (paretonormal_q(p) - mean).powi(2));
    let xc = 1.5 + 0.75 * CAP;
    let pareto_mean = 4.0 / 3.0 * (-0.5 / (xc * xc));
    assert!(
        (mean - 0.75 * pareto_mean).abs() < 1e-4,
        "quadrature mean {mean}"
    );
    let x = offsets(
        JitterDist::ParetoNormal,
        0.0,
        DelayCorrelation::Copula,
        N_DIST,
        4,
    );
    check_distribution("paretonormal", x, mean, var, paretonormal_q, f64::INFINITY);
}

#[test]
fn jitter_near_zero_delay_is_truncated_not_negative() {
    // Base delay 2 ms, jitter 10 ms: every distribution's lower tail is cut at -delay, by
    // conditioning (the shape above the cut is kept), so no delay is negative and the
    // probability mass just above 0 is not a spike.
    for dist in [JitterDist::Pareto, JitterDist::ParetoNormal] {
        let cfg = EdgeConfig {
            delay_ms: 2.0,
            jitter_ms: 10.0,
            jitter: dist,
            reorder: true,
            ..EdgeConfig::default()
        };
        let mut l: Link<()> = Link::new(&cfg, 5, 4).expect("valid");
        let mut zero = 0;
        for k in 0..20_000 {
            let now = f64::from(k);
            let r = l.offer(now, 8, ()).release_s().expect("kept");
            assert!(r >= now, "{dist:?}: negative delay");
            zero += usize::from(r == now);
            while l.poll(r).is_some() {}
        }
        assert!(
            zero < 10,
            "{dist:?}: {zero} zero delays (clamped, not truncated)"
        );
    }
}

// ---------------------------------------------------------------------------------------
// Correlated delay. n = 400 000, ρ = 0.6.
// Lag-1 autocorrelation: SE ≈ √((1-ρ²)/n) (Bartlett, AR(1)) <= 1/√n = 0.0016.
// Marginal under dependence: the empirical CDF's variance is inflated by at most
// (1+ρ)/(1-ρ) = 4, so the grid-KS bound is 2 · 1.95/√n = 0.0062.

const N_CORR: usize = 400_000;
const RHO: f64 = 0.6;

#[test]
fn copula_keeps_the_marginal_and_has_the_copula_correlation() {
    let inflate = ((1.0 + RHO) / (1.0 - RHO)).sqrt();
    let ks_bound = inflate * KS_C / (N_CORR as f64).sqrt();
    let r_tol = Z / (N_CORR as f64).sqrt();
    // Spearman's rho of a Gaussian copula with correlation ρ: (6/π)·asin(ρ/2) = 0.5804 —
    // distinguishable from ρ = 0.6 by 2.5 tolerances.
    let rho_s = 6.0 / PI * (RHO / 2.0).asin();

    // Uniform marginal: the offsets are an affine map of Φ(z), so Pearson = Spearman.
    let x = offsets(
        JitterDist::Uniform,
        RHO,
        DelayCorrelation::Copula,
        N_CORR,
        6,
    );
    let r = lag1(&x);
    let ks = ks_on_grid(&sorted(x), |p| 2.0 * p - 1.0, f64::INFINITY);
    println!(
        "copula uniform: lag-1 {r:.4} (want {rho_s:.4} ± {r_tol:.4}), KS {ks:.4} < {ks_bound:.4}"
    );
    assert!((r - rho_s).abs() < r_tol, "lag-1 {r}");
    assert!(ks < ks_bound, "marginal moved: KS {ks}");

    // Normal marginal: the offsets are z itself (up to the 4σ truncation): Pearson = ρ.
    let x = offsets(JitterDist::Normal, RHO, DelayCorrelation::Copula, N_CORR, 7);
    let r = lag1(&x);
    println!("copula normal: lag-1 {r:.4} (want {RHO} ± {r_tol:.4})");
    assert!((r - RHO).abs() < r_tol, "lag-1 {r}");
    let m = moments(&x);
    // Variance of dependent samples: SE ≈ √(2(1+ρ²)/((1-ρ²)n)) = 0.0033 (relative).
    let var_tol = Z * (2.0 * (1.0 + RHO * RHO) / ((1.0 - RHO * RHO) * N_CORR as f64)).sqrt();
    assert!((m.var - 0.998_93).abs() < var_tol, "var {}", m.var);

    // Pareto marginal: unchanged law, rank correlation (6/π)·asin(ρ/2).
    let x = offsets(JitterDist::Pareto, RHO, DelayCorrelation::Copula, N_CORR, 8);
    let rs = lag1(&ranks(&x));
    let ks = ks_on_grid(&sorted(x), pareto_q, CAP - 1e-9);
    println!("copula pareto: rank lag-1 {rs:.4} (want {rho_s:.4}), KS {ks:.4} < {ks_bound:.4}");
    assert!((rs - rho_s).abs() < r_tol, "rank lag-1 {rs}");
    assert!(ks < ks_bound, "marginal moved: KS {ks}");
}

#[test]
fn netem_correlation_reproduces_its_known_distortion() {
    // u_k = (1-ρ) v_k + ρ u_{k-1}: mean 1/2, Var = (1-ρ)/(1+ρ) · 1/12, lag-1 correlation ρ.
    // With uniform jitter the offset is 2u - 1, so its variance is (1-ρ)/(1+ρ)/3 = 1/12
    // (a quarter of the configured 1/3) and its lag-1 correlation is exactly ρ.
    let x = offsets(JitterDist::Uniform, RHO, DelayCorrelation::Netem, N_CORR, 9);
    let m = moments(&x);
    let want_var = (1.0 - RHO) / (1.0 + RHO) / 3.0;
    let var_tol =
        want_var * Z * (2.0 * (1.0 + RHO * RHO) / ((1.0 - RHO * RHO) * N_CORR as f64)).sqrt();
    let r = lag1(&x);
    let r_tol = Z / (N_CORR as f64).sqrt();
    let ks = ks_on_grid(&sorted(x), |p| 2.0 * p - 1.0, f64::INFINITY);
    println!(
        "netem uniform: mean {:.4}, var {:.5} (want {want_var:.5} ± {var_tol:.5}), lag-1 {r:.4}, KS vs uniform {ks:.3}",
        m.mean, m.var
    );
    assert!(m.mean.abs() < Z * (want_var * 4.0 / N_CORR as f64).sqrt());
    assert!((m.var - want_var).abs() < var_tol, "var {}", m.var);
    assert!((r - RHO).abs() < r_tol, "lag-1 {r}");
    // The marginal is far from the configured one (the copula's KS is < 0.0062).
    assert!(ks > 0.1, "netem form should distort the marginal: KS {ks}");

    // Pareto: the spread shrinks too (values crowd around the median).
    let x = offsets(JitterDist::Pareto, RHO, DelayCorrelation::Netem, N_CORR, 10);
    let var = moments(&x).var;
    println!("netem pareto: var {var:.4} vs 0.6739 configured");
    assert!(var < 0.5 * 0.6739, "pareto variance {var}");
}

// ---------------------------------------------------------------------------------------
// Loss. n = 1 000 000 decisions per model. Rates: SE from 100 batch means of 10 000
// (valid for the dependent sequences); mean run lengths: SE = sd of the runs/√(#runs).

const N_LOSS: usize = 1_000_000;

fn losses(loss: LossConfig, seed: u64) -> Vec<bool> {
    let cfg = EdgeConfig {
        loss,
        ..EdgeConfig::default()
    };
    let mut l: Link<()> = Link::new(&cfg, seed, 4).expect("valid");
    (0..N_LOSS)
        .map(|k| {
            let now = k as f64;
            let lost = matches!(l.offer(now, 8, ()), Verdict::Dropped(_));
            while l.poll(now).is_some() {}
            lost
        })
        .collect()
}

/// (rate, its batch-means SE).
fn rate(x: &[bool]) -> (f64, f64) {
    let batches: Vec<f64> = x
        .chunks(10_000)
        .map(|c| c.iter().filter(|&&b| b).count() as f64 / c.len() as f64)
        .collect();
    let k = batches.len() as f64;
    let mean = batches.iter().sum::<f64>() / k;
    let var = batches.iter().map(|b| (b - mean).powi(2)).sum::<f64>() / (k - 1.0);
    (mean, (var / k).sqrt())
}

/// (mean, SE) of the lengths of the runs of `value` (the first and last runs dropped).
fn runs(x: &[bool], value: bool) -> (f64, f64) {
    let mut lengths = Vec::new();
    let mut len = 0usize;
    for w in x.windows(2) {
        if w[1] == value {
            len += 1;
        }
        if w[1] != value && w[0] == value && len > 0 {
            lengths.push(len as f64);
            len = 0;
        }
    }
    let lengths = &lengths[1..];
    let n = lengths.len() as f64;
    let mean = lengths.iter().sum::<f64>() / n;
    let var = lengths.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

fn check(name: &str, got: (f64, f64), want: f64) {
    println!("{name}: {:.5} (want {want:.5} ± {:.5})", got.0, Z * got.1);
    assert!(
        (got.0 - want).abs() < Z * got.1,
        "{name}: {} vs {want}",
        got.0
    );
}

#[test]
fn markov_correlated_bernoulli_keeps_p_and_has_geometric_bursts() {
    let (p, rho) = (0.1, 0.5);
    let x = losses(
        LossConfig::Bernoulli {
            p,
            correlation: rho,
            correlation_model: LossCorrelation::Markov,
        },
        21,
    );
    check("markov rate", rate(&x), p);
    // P(lost | lost) = p + ρ(1-p): bursts geometric with mean 1/((1-p)(1-ρ)) = 2.222,
    // gaps mean 1/(p(1-ρ)) = 20.
    check(
        "markov burst",
        runs(&x, true),
        1.0 / ((1.0 - p) * (1.0 - rho)),
    );
    check("markov gap", runs(&x, false), 1.0 / (p * (1.0 - rho)));
    let ind: Vec<f64> = x.iter().map(|&b| f64::from(u8::from(b))).collect();
    let r = lag1(&ind);
    assert!(
        (r - rho).abs() < Z / (N_LOSS as f64).sqrt(),
        "indicator lag-1 {r}"
    );
}

/// `P(u <= p)` for the stationary law of `u = (1-ρ)v + ρu'`, by Monte Carlo of the
/// definition with an independent generator (SplitMix64 uniforms): 4 000 000 draws after a
/// burn-in. Returns (estimate, SE) with SE = √(q(1-q)·(1+ρ)/(1-ρ)/n), the AR(1)-style
/// inflation for the dependent draws.
fn netem_rate_reference(p: f64, rho: f64) -> (f64, f64) {
    let mut state = 0x1234_5678_u64;
    let mut uniform = || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut u = uniform();
    for _ in 0..1000 {
        u = (1.0 - rho) * uniform() + rho * u;
    }
    let n = 4_000_000;
    let mut hits = 0u32;
    for _ in 0..n {
        u = (1.0 - rho) * uniform() + rho * u;
        hits += u32::from(u <= p);
    }
    let q = f64::from(hits) / f64::from(n);
    (
        q,
        (q * (1.0 - q) * (1.0 + rho) / (1.0 - rho) / f64::from(n)).sqrt(),
    )
}

#[test]
fn netem_correlated_bernoulli_loses_less_than_p() {
    for (p, rho, seed) in [(0.1, 0.25, 22), (0.3, 0.5, 25)] {
        let cfg = LossConfig::Bernoulli {
            p,
            correlation: rho,
            correlation_model: LossCorrelation::Netem,
        };
        let x = losses(cfg, seed);
        let (got, got_se) = rate(&x);
        let numeric = cfg.mean_loss();
        let (mc, mc_se) = netem_rate_reference(p, rho);
        println!(
            "netem loss p {p} rho {rho}: rate {got:.5} ± {:.5}, mean_loss() {numeric:.5}, reference MC {mc:.5} ± {:.5}",
            Z * got_se,
            Z * mc_se
        );
        // The crate's numerical stationary law agrees with the reference Monte Carlo ...
        assert!(
            (numeric - mc).abs() < Z * mc_se,
            "mean_loss {numeric} vs {mc}"
        );
        // ... the link loses at that rate ...
        let tol = Z * (got_se * got_se + mc_se * mc_se).sqrt();
        assert!((got - mc).abs() < tol, "rate {got} vs {mc}");
        // ... which is well below the configured p: the documented distortion.
        assert!(got < 0.8 * p, "rate {got}");
    }
    // Uncorrelated, the netem form is plain Bernoulli.
    let plain = LossConfig::Bernoulli {
        p: 0.1,
        correlation: 0.0,
        correlation_model: LossCorrelation::Netem,
    };
    assert_eq!(plain.mean_loss(), 0.1);
}

#[test]
fn four_state_loss_matches_its_stationary_distribution() {
    let (p13, p31, p32, p23, p14) = (0.05, 0.4, 0.2, 0.5, 0.02);
    let cfg = LossConfig::FourState {
        p13,
        p31: Some(p31),
        p32: Some(p32),
        p23: Some(p23),
        p14: Some(p14),
    };
    // Balance equations: π ∝ (1, p13·p32/(p31·p23), p13/p31, p14).
    let w = [1.0, p13 * p32 / (p31 * p23), p13 / p31, p14];
    let sum: f64 = w.iter().sum();
    let pi = w.map(|v| v / sum);
    let loss = pi[2] + pi[3];
    // Loss runs start from 1 (to 3 or 4) or from 2 (to 3); as many gaps as bursts.
    let starts = pi[0] * (p13 + p14) + pi[1] * p23;
    let burst = loss / starts;
    let gap = (pi[0] + pi[1]) / starts;
    let stationary = cfg.four_state().expect("four-state").stationary();
    for (a, b) in stationary.iter().zip(pi) {
        assert!((a - b).abs() < 1e-12, "{stationary:?} vs {pi:?}");
    }
    assert!((cfg.mean_loss() - loss).abs() < 1e-12);
    let x = losses(cfg, 23);
    check("4-state rate", rate(&x), loss);
    check("4-state burst", runs(&x, true), burst);
    check("4-state gap", runs(&x, false), gap);
}

#[test]
fn four_state_with_tc_defaults_is_bernoulli() {
    // `loss state 0.1`: p31 = 0.9, p32 = 0, p23 = 1, p14 = 0, so a loss follows a loss with
    // probability 1 - p31 = 0.1 = p13: independent loss at rate 0.1, bursts 1/(1-0.1).
    let cfg: EdgeConfig =
        toml::from_str(r#"loss = { model = "four_state", p13 = 0.1 }"#).expect("parses");
    let q = cfg.loss.four_state().expect("four-state");
    assert_eq!((q.p31, q.p32, q.p23, q.p14), (0.9, 0.0, 1.0, 0.0));
    let x = losses(cfg.loss, 24);
    check("4-state default rate", rate(&x), 0.1);
    check("4-state default burst", runs(&x, true), 1.0 / 0.9);
}

// ---------------------------------------------------------------------------------------
// Corruption. 400 000 offers at p = 0.05: SE √(p(1-p)/n) = 0.000 34.

#[test]
fn corruption_rate_and_bit_indices() {
    let p = 0.05;
    let cfg = EdgeConfig {
        corrupt: p,
        ..EdgeConfig::default()
    };
    let mut l: Link<[u8; 16]> = Link::new(&cfg, 31, 4).expect("valid");
    let n = 400_000usize;
    let mut corrupted = 0usize;
    let mut bins = [0u32; 128];
    for k in 0..n {
        let now = k as f64;
        // Sizes 1..=16 bytes; the bit must lie within the size offered.
        let size = 1 + k % 16;
        let payload = [0xA5u8; 16];
        let v = l.offer(now, size, payload);
        let d = l.poll(now).expect("released at once");
        match v {
            Verdict::Corrupted { flip, .. } => {
                corrupted += 1;
                assert!(
                    flip.bit < 8 * size as u64,
                    "bit {} of {size} bytes",
                    flip.bit
                );
                assert_eq!(d.corrupt, Some(flip));
                if size == 16 {
                    bins[flip.bit as usize] += 1;
                }
                let mut bytes = d.item;
                assert!(flip.apply(&mut bytes[..size]));
                let changed: u32 = bytes
                    .iter()
                    .zip(payload)
                    .map(|(a, b)| (a ^ b).count_ones())
                    .sum();
                assert_eq!(changed, 1, "exactly one bit flips");
            }
            Verdict::Queued { .. } => assert_eq!(d.corrupt, None),
            Verdict::Dropped(r) => panic!("dropped: {r}"),
        }
    }
    let r = corrupted as f64 / n as f64;
    let tol = Z * (p * (1.0 - p) / n as f64).sqrt();
    println!("corruption rate {r:.5} (want {p} ± {tol:.5})");
    assert!((r - p).abs() < tol);
    assert_eq!(l.stats().corrupted, corrupted as u64);
    // Uniform over the 128 bits of a 16-byte message: χ² with 127 degrees of freedom stays
    // below 182 (its 0.999 quantile) for a uniform index.
    let total: u32 = bins.iter().sum();
    let expect = f64::from(total) / 128.0;
    let chi2: f64 = bins
        .iter()
        .map(|&c| (f64::from(c) - expect).powi(2) / expect)
        .sum();
    println!("bit index χ² {chi2:.1} over {total} corrupted 16-byte messages");
    assert!(chi2 < 182.0, "χ² {chi2}");
    // An empty message has no bit to flip.
    let mut l: Link<()> = Link::new(
        &EdgeConfig {
            corrupt: 1.0,
            ..EdgeConfig::default()
        },
        1,
        4,
    )
    .expect("valid");
    assert!(matches!(l.offer(0.0, 0, ()), Verdict::Queued { .. }));
}

// ---------------------------------------------------------------------------------------
// Configuration of the new options.

#[test]
fn new_options_parse_from_toml() {
    let cfg: NetemConfig = toml::from_str(
        r#"
        [default]
        delay_ms = 20.0
        jitter_ms = 5.0
        jitter = "paretonormal"
        delay_correlation = 0.25
        delay_correlation_model = "netem"
        corrupt = 0.001
        loss = { model = "bernoulli", p = 0.05, correlation = 0.3, correlation_model = "netem" }

        [[edges]]
        from = 0
        to = 1
        jitter = "pareto"
        loss = { model = "four_state", p13 = 0.01, p31 = 0.5, p32 = 0.1, p23 = 0.3, p14 = 0.002 }
        "#,
    )
    .expect("parses");
    cfg.validate().expect("valid");
    let d = &cfg.default;
    assert_eq!(d.jitter, JitterDist::ParetoNormal);
    assert_eq!(d.delay_correlation_model, DelayCorrelation::Netem);
    assert_eq!(
        d.loss,
        LossConfig::Bernoulli {
            p: 0.05,
            correlation: 0.3,
            correlation_model: LossCorrelation::Netem
        }
    );
    // Round trip.
    let text = toml::to_string(&cfg).expect("serializes");
    let back: NetemConfig = toml::from_str(&text).expect("re-parses");
    assert_eq!(back, cfg);
}

#[test]
fn new_options_are_validated_with_field_and_value() {
    let bad = [
        (
            "delay_correlation = 1.5",
            "default.delay_correlation",
            "1.5",
        ),
        (
            "delay_correlation = nan",
            "default.delay_correlation",
            "NaN",
        ),
        ("corrupt = -0.1", "default.corrupt", "-0.1"),
        (
            r#"loss = { model = "bernoulli", p = 0.1, correlation = 2.0 }"#,
            "default.loss.correlation",
            "2",
        ),
        (
            r#"loss = { model = "four_state", p13 = nan }"#,
            "default.loss.p13",
            "NaN",
        ),
        (
            r#"loss = { model = "four_state", p13 = 0.1, p23 = 1.1 }"#,
            "default.loss.p23",
            "1.1",
        ),
        (
            r#"loss = { model = "four_state", p13 = 0.6, p31 = 0.5, p32 = 0.0, p23 = 1.0, p14 = 0.5 }"#,
            "default.loss.p14",
            "0.5",
        ),
        (
            r#"loss = { model = "four_state", p13 = 0.1, p31 = 0.7, p32 = 0.4 }"#,
            "default.loss.p32",
            "0.4",
        ),
    ];
    for (line, field, got) in bad {
        let cfg: NetemConfig = toml::from_str(&format!("[default]\n{line}\n"))
            .unwrap_or_else(|e| panic!("{line}: {e}"));
        let err = cfg.validate().expect_err(line);
        assert_eq!(
            (err.field.as_str(), err.got.as_str()),
            (field, got),
            "{line}: {err}"
        );
    }
    // Unknown fields are errors, inside the new loss model too.
    for line in [
        r#"loss = { model = "four_state", p13 = 0.1, p41 = 0.5 }"#,
        r#"loss = { model = "bernoulli", p = 0.1, corr = 0.5 }"#,
        "delay_corelation = 0.5",
        r#"delay_correlation_model = "ar1""#,
        r#"jitter = "lognormal""#,
    ] {
        assert!(
            toml::from_str::<NetemConfig>(&format!("[default]\n{line}\n")).is_err(),
            "{line} accepted"
        );
    }
}

#[test]
fn same_seed_same_draws_for_every_new_model() {
    let cfg = EdgeConfig {
        delay_ms: 5.0,
        jitter_ms: 5.0,
        jitter: JitterDist::ParetoNormal,
        delay_correlation: 0.8,
        corrupt: 0.2,
        loss: LossConfig::FourState {
            p13: 0.1,
            p31: Some(0.5),
            p32: Some(0.3),
            p23: None,
            p14: Some(0.05),
        },
        ..EdgeConfig::default()
    };
    let trace = |seed| {
        let mut l: Link<()> = Link::new(&cfg, seed, 8).expect("valid");
        (0..5000)
            .map(|k| {
                let now = f64::from(k) * 0.01;
                let v = l.offer(now, 40, ());
                while l.poll(now).is_some() {}
                match v {
                    Verdict::Queued { release_s } => (release_s.to_bits(), u64::MAX),
                    Verdict::Corrupted { release_s, flip } => (release_s.to_bits(), flip.bit),
                    Verdict::Dropped(r) => (r as u64, 0),
                }
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(trace(77), trace(77));
    assert_ne!(trace(77), trace(78));
}
