//! Random-vector functional-link NN: `y^ = W^T phi(x)`, `phi(x) = sigma(V^T x + b)` with
//! fixed random input weights `V` (and bias `b`) drawn once from a seeded generator, so
//! only the output weights `W` are tuned online (thesis 3.3, 4.4).

use crate::math;
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Activation function of the hidden layer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Basis {
    /// Logistic sigmoid `1 / (1 + e^-z)` (chapter 3).
    Sigmoid,
    /// Hyperbolic tangent (chapters 4-5).
    Tanh,
}

impl Basis {
    /// The activation of one pre-activation `z`.
    #[cfg(test)]
    fn apply(self, z: f64) -> f64 {
        match self {
            Basis::Sigmoid => sigmoid(z),
            Basis::Tanh => tanh(z),
        }
    }

    /// The activation of every lane: one `match`, then a branch-free loop over the lanes
    /// that the compiler evaluates in SIMD registers (all neurons of a block at once
    /// instead of one libm `exp` call per neuron).
    #[inline(always)]
    fn apply_lanes<const L: usize>(self, z: [f64; L]) -> [f64; L] {
        match self {
            Basis::Sigmoid => math::map_lanes(z, sigmoid),
            Basis::Tanh => math::map_lanes(z, tanh),
        }
    }
}

/// Logistic sigmoid `1 / (1 + e^-z)` with the branch-free [`math::exp`] (clamped far
/// out in the tails, where the result is 0 or 1 to working precision).
#[inline(always)]
fn sigmoid(z: f64) -> f64 {
    1.0 / (1.0 + math::exp(-z))
}

/// `tanh z = sign(z) (1 - 2 / (e^{2|z|} + 1))`, with one branch-free [`math::exp`] where
/// libm's `tanh` pays for an `expm1` and more. `2|z|` is capped at 40, beyond which the
/// formula gives exactly 1 anyway (`2 / (e^40 + 1) < 2^-54`). Odd by construction,
/// exactly 0 at 0, exactly +-1 for large `|z|`, NaN for NaN. Its absolute error is a few
/// units in the last place of 1 (< 4.5e-16, see the test), the rounding level at which
/// the features enter `W^T phi`; unlike libm it does not keep full relative precision
/// for `|z| << 1` (not needed here).
#[inline(always)]
fn tanh(z: f64) -> f64 {
    let a = 2.0 * z.abs();
    // Written so that NaN passes through (it compares false).
    let a = if a > 40.0 { 40.0 } else { a };
    (1.0 - 2.0 / (math::exp(a) + 1.0)).copysign(z)
}

/// Shape and random draw of one FLNN's hidden layer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlnnConfig {
    /// Number of hidden neurons (the thesis uses 6).
    pub neurons: usize,
    /// Activation.
    pub basis: Basis,
    /// Input weights are uniform in `[-v_scale, v_scale]` (dimensionless per input unit).
    /// **[choice]**: the thesis says only "random".
    pub v_scale: f64,
    /// Draw a random bias per neuron (uniform in `[-v_scale, v_scale]`) when true;
    /// `sigma(V^T x)` without bias when false.
    pub bias: bool,
    /// Seed of the draw, derived from the scenario seed and the node.
    pub seed: u64,
}

/// Neurons are evaluated in blocks of this many, so that one block's partial sums stay in
/// registers while the inputs stream past.
const BLOCK: usize = 4;

/// A hidden layer with fixed random weights; evaluating it never allocates.
#[derive(Clone, Debug)]
pub struct Flnn {
    basis: Basis,
    inputs: usize,
    /// Input weights `V` (neurons x inputs) by neuron block: the weight of input `j` into
    /// neuron `b BLOCK + i` is `v[b inputs + j][i]`; zero past the last neuron.
    v: Vec<[f64; BLOCK]>,
    /// Biases by neuron block, zero past the last neuron.
    bias: Vec<[f64; BLOCK]>,
    phi: DVector<f64>,
}

impl Flnn {
    /// Draws the hidden layer for `inputs` inputs.
    pub fn new(inputs: usize, cfg: &FlnnConfig) -> Self {
        Self::stacked(inputs, std::slice::from_ref(cfg))
    }

    /// The hidden layers of several nets that read the same `inputs` inputs (one per input
    /// channel of a law), drawn each from its own config exactly as [`Flnn::new`] draws it
    /// and stacked into one layer: net `n`'s neurons follow those of nets `0..n`. One
    /// [`Flnn::features`] pass then evaluates every net, with no half-empty neuron block
    /// per net; each neuron's arithmetic is the same as alone, so the features are
    /// bit-identical. Every config must have the same basis (panics otherwise).
    pub fn stacked(inputs: usize, cfgs: &[FlnnConfig]) -> Self {
        let basis = cfgs.first().map_or(Basis::Tanh, |c| c.basis);
        assert!(
            cfgs.iter().all(|c| c.basis == basis),
            "stacked nets of different bases"
        );
        let neurons: usize = cfgs.iter().map(|c| c.neurons).sum();
        let blocks = neurons.div_ceil(BLOCK);
        let mut packed = vec![[0.0; BLOCK]; blocks * inputs];
        let mut padded_bias = vec![[0.0; BLOCK]; blocks];
        let mut first = 0;
        for cfg in cfgs {
            let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
            let s = cfg.v_scale;
            // Draw order (V column by column, then the biases) fixes the features of a seed.
            let v = DMatrix::from_fn(cfg.neurons, inputs, |_, _| rng.random_range(-s..=s));
            let bias = DVector::from_fn(cfg.neurons, |_, _| {
                if cfg.bias {
                    rng.random_range(-s..=s)
                } else {
                    0.0
                }
            });
            for k in 0..cfg.neurons {
                let (b, i) = ((first + k) / BLOCK, (first + k) % BLOCK);
                for j in 0..inputs {
                    packed[b * inputs + j][i] = v[(k, j)];
                }
                padded_bias[b][i] = bias[k];
            }
            first += cfg.neurons;
        }
        Flnn {
            basis,
            inputs,
            v: packed,
            bias: padded_bias,
            phi: DVector::zeros(neurons),
        }
    }

    /// Number of neurons.
    pub fn neurons(&self) -> usize {
        self.phi.len()
    }

    /// Evaluates `phi(x) = sigma(V^T x + b)` in place and returns it. `x.len()` must equal
    /// the input count.
    pub fn features(&mut self, x: &[f64]) -> &DVector<f64> {
        debug_assert_eq!(x.len(), self.inputs);
        let phi = self.phi.as_mut_slice();
        let blocks = self.v.chunks_exact(self.inputs).zip(&self.bias);
        for ((weights, bias), out) in blocks.zip(phi.chunks_mut(BLOCK)) {
            // z_k = b_k + sum_j V_kj x_j, as two sums in order (first and second half of
            // the inputs) added at the end: two shorter chains of dependent additions.
            let half = x.len() / 2;
            let mut z = *bias;
            for (w, xj) in weights[..half].iter().zip(&x[..half]) {
                for (zi, wi) in z.iter_mut().zip(w) {
                    *zi += wi * xj;
                }
            }
            let mut rest = [0.0; BLOCK];
            for (w, xj) in weights[half..].iter().zip(&x[half..]) {
                for (zi, wi) in rest.iter_mut().zip(w) {
                    *zi += wi * xj;
                }
            }
            for (zi, ri) in z.iter_mut().zip(rest) {
                *zi += ri;
            }
            // Element by element: a `copy_from_slice` of a run-time length is a libm
            // `memcpy` call, costlier than the few moves.
            for (o, a) in out.iter_mut().zip(self.basis.apply_lanes(z)) {
                *o = a;
            }
        }
        &self.phi
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(seed: u64) -> FlnnConfig {
        FlnnConfig {
            neurons: 6,
            basis: Basis::Sigmoid,
            v_scale: 1.0,
            bias: true,
            seed,
        }
    }

    #[test]
    fn same_seed_same_features_other_seed_other_features() {
        let x = [0.3, -1.2, 2.0];
        let a = Flnn::new(3, &cfg(7)).features(&x).clone();
        let b = Flnn::new(3, &cfg(7)).features(&x).clone();
        let c = Flnn::new(3, &cfg(8)).features(&x).clone();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    /// The one-`exp` tanh agrees with libm's to a few ulps of 1, is odd, and saturates.
    #[test]
    fn fast_tanh_matches_libm_at_rounding_level() {
        let mut worst = 0.0f64;
        for i in -200_000..=200_000 {
            let z = i as f64 * 1e-4 + 1e-7;
            worst = worst.max((tanh(z) - z.tanh()).abs());
            assert_eq!(tanh(-z), -tanh(z));
        }
        assert!(worst < 4.5e-16, "max |error| {worst:e}");
        assert_eq!(tanh(0.0), 0.0);
        assert_eq!(tanh(800.0), 1.0);
        assert_eq!(tanh(-800.0), -1.0);
        assert!(tanh(f64::NAN).is_nan());
    }

    /// The blocked evaluation is `sigma(V^T x + b)` with V and b as drawn, for neuron
    /// counts that do and do not fill whole blocks.
    #[test]
    fn features_are_the_activation_of_the_drawn_affine_map() {
        for neurons in [1, 4, 6, 9] {
            let c = FlnnConfig { neurons, ..cfg(3) };
            let mut rng = ChaCha8Rng::seed_from_u64(c.seed);
            let v = DMatrix::from_fn(neurons, 5, |_, _| rng.random_range(-1.0..=1.0));
            let b = DVector::from_fn(neurons, |_, _| rng.random_range(-1.0..=1.0));
            let x = [0.3, -1.2, 2.0, 0.1, -0.4];
            let want = (&v * DVector::from_column_slice(&x) + b).map(|z| Basis::Sigmoid.apply(z));
            let got = Flnn::new(5, &c).features(&x).clone();
            assert!((got - want).amax() < 1e-15, "{neurons} neurons");
        }
    }

    /// A stacked layer's features are each net's own features, bit for bit, in order,
    /// whether or not a net fills whole neuron blocks.
    #[test]
    fn stacked_nets_give_each_nets_features_exactly() {
        let x = [0.3, -1.2, 2.0, 0.1, -0.4, 0.7, 1.5, -2.2];
        for neurons in [3, 4, 6] {
            let cfgs: Vec<_> = (0..3)
                .map(|k| FlnnConfig {
                    neurons,
                    basis: Basis::Tanh,
                    ..cfg(20 + k)
                })
                .collect();
            let stacked = Flnn::stacked(x.len(), &cfgs).features(&x).clone();
            assert_eq!(stacked.len(), 3 * neurons);
            for (c, part) in cfgs.iter().zip(stacked.as_slice().chunks(neurons)) {
                let alone = Flnn::new(x.len(), c).features(&x).clone();
                assert_eq!(part, alone.as_slice(), "{neurons} neurons, seed {}", c.seed);
            }
        }
    }

    #[test]
    fn basis_ranges() {
        let mut s = Flnn::new(2, &cfg(1));
        assert!(s
            .features(&[50.0, -50.0])
            .iter()
            .all(|p| (0.0..=1.0).contains(p)));
        let mut t = Flnn::new(
            2,
            &FlnnConfig {
                basis: Basis::Tanh,
                bias: false,
                ..cfg(1)
            },
        );
        assert!(t.features(&[0.0, 0.0]).iter().all(|p| *p == 0.0));
    }
}
