//! The external-torque estimate `τ̂_ext` seen by the controller, from the true external torque:
//! `τ̂ = lowpass(delay(τ)) + bias + noise`, each stage optional (default: exact); the bias is one
//! value per joint (or one for all), the noise white Gaussian, optionally clamped to `±noise_bound`.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use safeteach::PerJoint;
use safeteach_dynamics::JointVec;
use serde::{Deserialize, Serialize};

/// Sensor settings.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorSettings {
    /// Standard deviation of white Gaussian noise on each joint's estimate (Nm).
    pub noise_std: f64,
    /// Bound on each noise sample (Nm): every sample is clamped to `±noise_bound`, so that the
    /// estimate's error is bounded (`|bias| + noise_bound` before filter and delay) and a declared
    /// `controller.external_torque_error` can cover it. Absent: unbounded Gaussian noise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub noise_bound: Option<f64>,
    /// Constant bias added to each joint's estimate (Nm): one number for every joint, or one per
    /// joint.
    pub bias: PerJoint,
    /// Cut-off of a first-order low-pass filter (Hz); 0 = off.
    pub lowpass_hz: f64,
    /// Delay in control periods.
    pub delay_steps: usize,
}

/// Most delay steps supported (a ring buffer of this length is allocated once).
pub const MAX_DELAY: usize = 1000;

/// The stateful estimator.
#[derive(Clone, Debug)]
pub struct TorqueSensor<const N: usize> {
    settings: SensorSettings,
    buffer: Vec<JointVec<N>>,
    head: usize,
    filtered: Option<JointVec<N>>,
    rng: ChaCha8Rng,
    dt: f64,
}

impl<const N: usize> TorqueSensor<N> {
    /// A sensor with its own seeded noise stream.
    pub fn new(settings: SensorSettings, dt: f64, seed: u64) -> Self {
        let len = settings.delay_steps.min(MAX_DELAY) + 1;
        Self {
            buffer: vec![JointVec::zeros(); len],
            head: 0,
            filtered: None,
            rng: ChaCha8Rng::seed_from_u64(seed),
            dt,
            settings,
        }
    }

    fn gaussian(&mut self) -> f64 {
        // Box–Muller.
        let u1: f64 = self.rng.random::<f64>().max(f64::MIN_POSITIVE);
        let u2: f64 = self.rng.random::<f64>();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }

    /// The estimate for this control period given the true external torque.
    pub fn measure(&mut self, truth: &JointVec<N>) -> JointVec<N> {
        let len = self.buffer.len();
        self.buffer[self.head] = *truth;
        let delayed = self.buffer[(self.head + 1) % len];
        self.head = (self.head + 1) % len;
        let delayed = if len == 1 { *truth } else { delayed };
        let s = &self.settings;
        let out = if s.lowpass_hz > 0.0 {
            let a = 1.0 - (-2.0 * std::f64::consts::PI * s.lowpass_hz * self.dt).exp();
            let f = match self.filtered {
                Some(prev) => prev + (delayed - prev) * a,
                None => delayed,
            };
            self.filtered = Some(f);
            f
        } else {
            delayed
        };
        let std = s.noise_std;
        let mut noisy = out + JointVec::<N>::from_fn(|i, _| s.bias.get(i));
        if std > 0.0 {
            let bound = s.noise_bound.unwrap_or(f64::INFINITY);
            for i in 0..N {
                noisy[i] += (std * self.gaussian()).clamp(-bound, bound);
            }
        }
        noisy
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_exact_and_delay_delays() {
        let mut s = TorqueSensor::<2>::new(SensorSettings::default(), 1e-3, 1);
        let x = JointVec::<2>::new(1.0, -2.0);
        assert_eq!(s.measure(&x), x);
        let mut d = TorqueSensor::<2>::new(
            SensorSettings {
                delay_steps: 2,
                ..Default::default()
            },
            1e-3,
            1,
        );
        let seq: Vec<_> = (0..5)
            .map(|k| d.measure(&JointVec::<2>::new(k as f64, 0.0))[0])
            .collect();
        assert_eq!(seq, vec![0.0, 0.0, 0.0, 1.0, 2.0]);
    }

    /// With a bound, every sample of the noise stays within it, and the samples are the
    /// unbounded ones clamped (the same draws).
    #[test]
    fn noise_bound_clamps_the_same_draws() {
        let x = JointVec::<2>::zeros();
        let make = |noise_bound| {
            TorqueSensor::<2>::new(
                SensorSettings {
                    noise_std: 0.5,
                    noise_bound,
                    ..Default::default()
                },
                1e-3,
                7,
            )
        };
        let (mut free, mut bounded) = (make(None), make(Some(0.2)));
        let mut clamped = 0;
        for _ in 0..1000 {
            let (a, b) = (free.measure(&x), bounded.measure(&x));
            for i in 0..2 {
                assert_eq!(b[i], a[i].clamp(-0.2, 0.2));
                clamped += usize::from(a[i].abs() > 0.2);
            }
        }
        // P(|N(0, 0.5²)| > 0.2) ≈ 0.69: most of the 2000 samples are clamped.
        assert!(clamped > 1000, "{clamped}");
    }

    #[test]
    fn bias_is_per_joint_and_a_scalar_means_every_joint() {
        let x = JointVec::<2>::new(1.0, -2.0);
        let sensor = |bias| {
            TorqueSensor::<2>::new(
                SensorSettings {
                    bias,
                    ..Default::default()
                },
                1e-3,
                1,
            )
        };
        let each = PerJoint::Each(vec![0.25, -0.5, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(sensor(each).measure(&x), JointVec::<2>::new(1.25, -2.5));
        let all = PerJoint::All(0.25);
        assert_eq!(sensor(all).measure(&x), JointVec::<2>::new(1.25, -1.75));
    }
}
