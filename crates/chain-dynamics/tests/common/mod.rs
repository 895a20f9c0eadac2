//! Shared helpers for the integration tests.
#![allow(dead_code, clippy::needless_range_loop)]

use chain_dynamics::{Chain, ChainData, Link};
use gaits::{GaitError, ShapeTrajectory};

/// A shape trajectory with a random-looking but smooth, analytic motion per joint:
/// `phi_j = a_j sin(w_j t + p_j) + o_j`.
#[derive(Clone, Debug)]
pub struct Wiggle {
    pub amp: Vec<f64>,
    pub freq: Vec<f64>,
    pub phase: Vec<f64>,
    pub offset: Vec<f64>,
}

impl ShapeTrajectory for Wiggle {
    fn joint_count(&self) -> usize {
        self.amp.len()
    }
    fn period(&self) -> Option<f64> {
        None
    }
    fn evaluate(
        &self,
        t: f64,
        a: &mut [f64],
        v: &mut [f64],
        acc: &mut [f64],
    ) -> Result<(), GaitError> {
        for j in 0..self.amp.len() {
            let (s, c) = (self.freq[j] * t + self.phase[j]).sin_cos();
            a[j] = self.amp[j] * s + self.offset[j];
            v[j] = self.amp[j] * self.freq[j] * c;
            acc[j] = -self.amp[j] * self.freq[j] * self.freq[j] * s;
        }
        Ok(())
    }
    fn angles(&self, t: f64, a: &mut [f64]) -> Result<(), GaitError> {
        for j in 0..self.amp.len() {
            a[j] = self.amp[j] * (self.freq[j] * t + self.phase[j]).sin() + self.offset[j];
        }
        Ok(())
    }
}

/// A deterministic pseudo-random generator (SplitMix64) for test inputs.
pub struct TestRng(pub u64);
impl TestRng {
    pub fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

pub fn random_chain(rng: &mut TestRng, n: usize) -> Chain {
    let links = (0..n)
        .map(|_| {
            Link::plate(
                rng.range(0.02, 0.06),
                rng.range(0.0, 0.03),
                rng.range(0.01, 0.08),
            )
            .unwrap()
        })
        .collect();
    Chain::new(links).unwrap()
}

pub fn random_wiggle(rng: &mut TestRng, joints: usize) -> Wiggle {
    Wiggle {
        amp: (0..joints).map(|_| rng.range(0.1, 0.8)).collect(),
        freq: (0..joints).map(|_| rng.range(2.0, 9.0)).collect(),
        phase: (0..joints).map(|_| rng.range(-3.0, 3.0)).collect(),
        offset: (0..joints).map(|_| rng.range(-0.3, 0.3)).collect(),
    }
}

pub fn data_at(chain: &Chain, gait: &impl ShapeTrajectory, t: f64) -> ChainData {
    let m = chain.joint_count();
    let (mut r, mut rd, mut rdd) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
    gait.evaluate(t, &mut r, &mut rd, &mut rdd).unwrap();
    let mut data = ChainData::new(chain);
    data.set_shape(chain, &r, &rd, &rdd).unwrap();
    data
}
