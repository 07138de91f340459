//! From traces to network inputs: gravity once per trace ([`Pipeline::prepare`]), then
//! rotation + features per epoch ([`Pipeline::features`], [`Pipeline::sequences`]), the hot
//! path of training-time augmentation.
//!
//! ```
//! use magcore::pipeline::Pipeline;
//! use magcore::rotation::RotationSpec;
//! use magcore::{Trace, TraceMeta};
//! use nalgebra::{Rotation3, Vector3};
//! let n = 300;
//! let trace = Trace {
//!     meta: TraceMeta { building: "sim".into(), trial: "1".into(), ..Default::default() },
//!     rate_hz: 50.0,
//!     t_s: (0..n).map(|i| i as f64 / 50.0).collect(),
//!     mag_ut: (0..n).map(|i| Vector3::new(20.0, (i as f64 * 0.05).sin() * 5.0, -45.0)).collect(),
//!     acc_ms2: vec![Vector3::new(0.0, 0.0, 9.81); n],
//!     gyro_rads: None,
//!     pos_m: Some((0..n).map(|i| [i as f64 * 0.02, 0.0]).collect()),
//!     z_m: None,
//!     world_from_device: None,
//! };
//! let pipe = Pipeline::default(); // inv features, zero-phase Butterworth, mag+gravity rotation
//! let prepared = pipe.prepare(&trace).unwrap();
//! let plain = pipe.features(&prepared, &RotationSpec::None, 0).unwrap();
//! let turned = pipe.features(&prepared, &"random:45".parse().unwrap(), 7).unwrap();
//! assert_eq!(plain.channels, 2);
//! assert!(plain.data.iter().zip(&turned.data).all(|(a, b)| (a - b).abs() < 1e-3));
//! let set = pipe.sequences(&[prepared], &RotationSpec::None, 0).unwrap();
//! assert_eq!(set.trace_ids, vec!["sim/1".to_string()]);
//! ```
use nalgebra::{Rotation3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::features::{self, FeatureMatrix, FeatureSet};
use crate::gravity::{GravityConfig, estimate_up};
use crate::rotation::{RotationMode, RotationProcess, RotationSpec, rotate_gyro};
use crate::trace::{Trace, TraceMeta};
use crate::window::SequenceSet;

/// How traces become features: which features, which gravity estimator, what rotations rotate.
///
/// The default gravity estimator is the offline zero-phase Butterworth. A model meant for
/// streaming, on-device use (causal filters only) should be trained with a causal estimator
/// too (`zero_phase: false`, or Madgwick): otherwise its `Mg` input differs between training
/// and use.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Pipeline {
    /// Network input features.
    pub features: FeatureSet,
    /// Up-direction estimator (used by `inv`).
    pub gravity: GravityConfig,
    /// What an augmentation rotation is applied to.
    pub rotation_mode: RotationMode,
    /// Longer context: the features (computed at the trace's rate) are averaged over blocks
    /// of this many samples, and a block's position is that of its last sample. 1 (the
    /// default) is the paper's 50 Hz; 5 gives 10 Hz, so a 200-sample window spans 20 s.
    pub decimate: usize,
}

impl Default for Pipeline {
    /// `inv` features, zero-phase Butterworth at 0.5 Hz, [`RotationMode::MagAndGravity`],
    /// no decimation.
    fn default() -> Self {
        Pipeline {
            features: FeatureSet::Inv,
            gravity: GravityConfig::default(),
            rotation_mode: RotationMode::MagAndGravity,
            decimate: 1,
        }
    }
}

/// A trace with its gravity estimate computed once.
#[derive(Debug, Clone, PartialEq)]
pub struct Prepared {
    /// Trace identifier ([`trace_id`]).
    pub id: String,
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// Sample times, s.
    pub t_s: Vec<f64>,
    /// Magnetometer, µT, sensor frame.
    pub mag_ut: Vec<Vector3<f64>>,
    /// Unit up-vectors, sensor frame (empty when the pipeline's features are `raw`).
    pub g_up: Vec<Vector3<f64>>,
    /// Accelerometer, m/s².
    pub acc_ms2: Vec<Vector3<f64>>,
    /// Gyroscope, rad/s, when present.
    pub gyro_rads: Option<Vec<Vector3<f64>>>,
    /// Ground-truth (x, y), m; `None` for a recording without ground truth.
    pub pos_m: Option<Vec<[f64; 2]>>,
}

impl Prepared {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    /// True when there is no sample.
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }
}

/// Identifier of a trace for reports and split manifests: `building/floor/trial`, leaving
/// out empty parts (the source path when all are empty).
pub fn trace_id(meta: &TraceMeta) -> String {
    let parts: Vec<&str> = [
        meta.building.as_str(),
        meta.floor.as_deref().unwrap_or(""),
        meta.trial.as_str(),
    ]
    .into_iter()
    .filter(|s| !s.is_empty())
    .collect();
    if parts.is_empty() {
        meta.source.clone()
    } else {
        parts.join("/")
    }
}

/// Seed of trace `i` derived from a run seed (splitmix64 of both), so that traces get
/// independent rotation processes whatever their order of processing.
pub fn trace_seed(seed: u64, i: usize) -> u64 {
    let mut z = seed
        ^ (i as u64)
            .wrapping_add(1)
            .wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Pipeline {
    /// Validates `trace` and estimates its gravity once (only for `inv` features).
    pub fn prepare(&self, trace: &Trace) -> Result<Prepared> {
        trace.validate()?;
        let g_up = match self.features {
            FeatureSet::Inv => estimate_up(&self.gravity, trace)?,
            FeatureSet::Raw => Vec::new(),
        };
        Ok(Prepared {
            id: trace_id(&trace.meta),
            rate_hz: trace.rate_hz,
            t_s: trace.t_s.clone(),
            mag_ut: trace.mag_ut.clone(),
            g_up,
            acc_ms2: trace.acc_ms2.clone(),
            gyro_rads: trace.gyro_rads.clone(),
            pos_m: trace.pos_m.clone(),
        })
    }

    /// Features of `p` after the rotation `rot` (seeded by `seed`), per [`Pipeline::rotation_mode`].
    pub fn features(&self, p: &Prepared, rot: &RotationSpec, seed: u64) -> Result<FeatureMatrix> {
        let mut out = FeatureMatrix {
            channels: self.features.channels(),
            n_samples: 0,
            data: Vec::new(),
        };
        self.features_into(p, rot, seed, &mut out)?;
        Ok(out)
    }

    /// Like [`Pipeline::features`], reusing `out`'s buffer.
    pub fn features_into(
        &self,
        p: &Prepared,
        rot: &RotationSpec,
        seed: u64,
        out: &mut FeatureMatrix,
    ) -> Result<()> {
        let n = p.len();
        if p.mag_ut.len() != n {
            return Err(Error::data(
                &p.id,
                format!("{} magnetometer samples, time has {n}", p.mag_ut.len()),
            ));
        }
        let rot = rot.check()?;
        let process = if rot.is_identity() {
            None
        } else {
            Some(RotationProcess::new(
                &rot,
                p.t_s.last().copied().unwrap_or(0.0),
                seed,
            ))
        };
        let rotate = process.as_ref().map(|p_| move |i: usize| p_.at(p.t_s[i]));
        let rotate = rotate
            .as_ref()
            .map(|f| f as &dyn Fn(usize) -> Rotation3<f64>);
        let inv_needs_gravity = || {
            Error::data(
                &p.id,
                format!(
                    "{} gravity samples for {n} samples: prepare the trace with inv features",
                    p.g_up.len()
                ),
            )
        };
        match (self.features, self.rotation_mode, process.as_ref()) {
            (FeatureSet::Inv, _, _) if p.g_up.len() != n => return Err(inv_needs_gravity()),
            (FeatureSet::Inv, RotationMode::RawAccel, Some(proc_)) => {
                self.raw_accel_features_into(p, proc_, out)?
            }
            (set, _, _) => features::compute_into(set, &p.mag_ut, &p.g_up, rotate, out)?,
        }
        Ok(())
    }

    /// `inv` features under [`RotationMode::RawAccel`]: the rotation is applied to the raw
    /// accelerometer (and gyroscope), gravity is estimated again from the rotated data.
    fn raw_accel_features_into(
        &self,
        p: &Prepared,
        process: &RotationProcess,
        out: &mut FeatureMatrix,
    ) -> Result<()> {
        let n = p.len();
        let rots: Vec<_> = p.t_s.iter().map(|&t| process.at(t)).collect();
        let acc: Vec<_> = p.acc_ms2.iter().zip(&rots).map(|(a, r)| r * a).collect();
        let gyro = p.gyro_rads.as_ref().map(|g| {
            let mut v = Vec::with_capacity(n);
            rotate_gyro(g, &rots, p.rate_hz, &mut v);
            v
        });
        let g = crate::gravity::estimate_up_from(&self.gravity, &acc, gyro.as_deref(), p.rate_hz)
            .map_err(|e| match e {
            Error::Data { message, .. } => Error::data(&p.id, message),
            other => other,
        })?;
        let mag: Vec<_> = p.mag_ut.iter().zip(&rots).map(|(m, r)| r * m).collect();
        features::compute_into(FeatureSet::Inv, &mag, &g, None, out)?;
        Ok(())
    }

    /// Features of every prepared trace, trace `i` rotated with seed [`trace_seed`]`(seed, i)`,
    /// decimated by [`Pipeline::decimate`].
    pub fn sequences(
        &self,
        prepared: &[Prepared],
        rot: &RotationSpec,
        seed: u64,
    ) -> Result<SequenceSet> {
        let d = self.check_decimate()?;
        let mut set = SequenceSet::default();
        for (i, p) in prepared.iter().enumerate() {
            let f = self.features(p, rot, trace_seed(seed, i))?;
            if d == 1 {
                set.push(p.id.clone(), f, p.pos_m.clone())?;
            } else {
                let (f, pos) = features::decimate(&f, p.pos_m.as_deref(), d)?;
                set.push(p.id.clone(), f, pos)?;
            }
        }
        Ok(set)
    }

    /// The trace sample a sample of a [`Pipeline::sequences`] set ends at: `k·d + d − 1`.
    ///
    /// ```
    /// use magcore::pipeline::Pipeline;
    /// let p = Pipeline { decimate: 5, ..Pipeline::default() };
    /// assert_eq!(p.source_index(0), 4);
    /// assert_eq!(Pipeline::default().source_index(7), 7);
    /// ```
    pub fn source_index(&self, k: usize) -> usize {
        let d = self.decimate.max(1);
        k * d + d - 1
    }

    fn check_decimate(&self) -> Result<usize> {
        if self.decimate == 0 {
            return Err(Error::config(
                "decimate",
                "must be at least 1 (1 = no decimation)",
            ));
        }
        Ok(self.decimate)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::window::WindowConfig;
    use proptest::prelude::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    /// The default pipeline with `raw` features.
    fn raw_pipeline() -> Pipeline {
        Pipeline {
            features: FeatureSet::Raw,
            ..Pipeline::default()
        }
    }

    /// A tilted walking phone with a varying field, gyro included.
    fn trace(n: usize, seed: u64) -> Trace {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
        let nz = Normal::new(0.0, 0.3).unwrap();
        let t_s: Vec<f64> = (0..n).map(|i| i as f64 / 50.0).collect();
        let q = nalgebra::UnitQuaternion::from_euler_angles(0.3, -0.2, 1.0);
        let mag_ut = t_s
            .iter()
            .map(|t| {
                q.inverse_transform_vector(&Vector3::new(
                    5.0 * (0.7 * t).sin(),
                    20.0 + 3.0 * (1.3 * t).cos(),
                    -45.0,
                ))
            })
            .collect();
        let acc_ms2 = t_s
            .iter()
            .map(|t| {
                let shake = Vector3::new((11.0 * t).sin(), (7.0 * t).cos(), 0.5 * (13.0 * t).sin());
                q.inverse_transform_vector(&(shake + Vector3::new(0.0, 0.0, 9.81)))
                    + Vector3::from_fn(|_, _| nz.sample(&mut rng))
            })
            .collect();
        Trace {
            meta: TraceMeta {
                building: "b".into(),
                trial: format!("{seed}"),
                ..Default::default()
            },
            rate_hz: 50.0,
            pos_m: Some(t_s.iter().map(|t| [*t, 0.0]).collect()),
            t_s,
            mag_ut,
            acc_ms2,
            gyro_rads: Some(vec![Vector3::zeros(); n]),
            z_m: None,
            world_from_device: None,
        }
    }

    /// Training (offline) and serving (streaming) compute the same features: one trace
    /// through [`Pipeline::sequences`] and through [`features::StreamFeatures`], with the
    /// causal gravity both paths share, decimated by 1 and by 5. The phone rests for the
    /// first second, so the offline filter's start (steady state of the first samples' mean)
    /// equals the stream's (steady state of the first sample).
    #[test]
    fn offline_and_streaming_features_agree() {
        let mut t = trace(1500, 4);
        let rest = t.acc_ms2[0];
        for a in t.acc_ms2.iter_mut().take(60) {
            *a = rest;
        }
        for (set, d) in [
            (FeatureSet::Inv, 1),
            (FeatureSet::Inv, 5),
            (FeatureSet::Raw, 5),
        ] {
            let gravity = GravityConfig::Butterworth {
                cutoff_hz: 0.5,
                zero_phase: false,
            };
            let pipe = Pipeline {
                features: set,
                gravity,
                decimate: d,
                ..Pipeline::default()
            };
            let offline = pipe
                .sequences(&[pipe.prepare(&t).unwrap()], &RotationSpec::None, 0)
                .unwrap();
            let f = &offline.features[0];
            let mut stream = features::StreamFeatures::new(set, &gravity, 50.0, d).unwrap();
            let mut out = [0f32; 3];
            let mut k = 0;
            for i in 0..t.len() {
                let (m, a) = (t.mag_ut[i], t.acc_ms2[i]);
                if stream
                    .push(
                        &features::ImuSample {
                            t_s: t.t_s[i],
                            mag_ut: m.into(),
                            acc_ms2: a.into(),
                            gyro_rads: None,
                        },
                        &mut out,
                    )
                    .unwrap()
                {
                    for (c, &got) in out.iter().enumerate().take(set.channels()) {
                        let want = f.channel(c)[k];
                        assert!(
                            (got - want).abs() <= 1e-6 * want.abs().max(1.0),
                            "{set} d={d} sample {k} channel {c}: stream {got} offline {want}"
                        );
                    }
                    k += 1;
                }
            }
            assert_eq!(k, f.n_samples, "{set} d={d}");
        }
    }

    fn max_rel(a: &FeatureMatrix, b: &FeatureMatrix) -> f32 {
        a.data
            .iter()
            .zip(&b.data)
            .map(|(x, y)| (x - y).abs() / x.abs().max(1.0))
            .fold(0.0, f32::max)
    }

    /// The features of `p` under the rotation `spec` (e.g. `fixed:all:40`) drawn with `seed`.
    fn rotated(pipe: &Pipeline, p: &Prepared, spec: &str, seed: u64) -> FeatureMatrix {
        pipe.features(p, &spec.parse().unwrap(), seed).unwrap()
    }

    #[test]
    fn pipeline_config_rejects_unknown_fields_and_defaults_missing_ones() {
        let p: Pipeline = toml::from_str("features = \"raw\"").unwrap();
        assert_eq!(p, raw_pipeline());
        let p: Pipeline = toml::from_str(
            "rotation_mode = \"raw_accel\"\n[gravity]\nkind = \"madgwick\"\nbeta = 0.05\n",
        )
        .unwrap();
        assert_eq!(p.gravity, GravityConfig::Madgwick { beta: 0.05 });
        let typo = toml::from_str::<Pipeline>("feature = \"raw\"");
        crate::testing::err_containing(typo, &["unknown field"]);
    }

    #[test]
    fn unrotated_features_match_features_compute() {
        let t = trace(400, 1);
        let pipe = Pipeline::default();
        let p = pipe.prepare(&t).unwrap();
        let want = crate::features::compute(FeatureSet::Inv, &t.mag_ut, &p.g_up).unwrap();
        assert_eq!(pipe.features(&p, &RotationSpec::None, 0).unwrap(), want);
        let raw = raw_pipeline();
        let want = crate::features::compute(FeatureSet::Raw, &t.mag_ut, &[]).unwrap();
        assert_eq!(
            raw.features(&raw.prepare(&t).unwrap(), &RotationSpec::None, 0)
                .unwrap(),
            want
        );
    }

    #[test]
    fn raw_accel_mode_reestimates_gravity_nearly_invariantly_under_fixed_rotation() {
        let t = trace(1000, 2);
        let pipe = Pipeline {
            rotation_mode: RotationMode::RawAccel,
            ..Pipeline::default()
        };
        let p = pipe.prepare(&t).unwrap();
        let a = rotated(&pipe, &p, "none", 0);
        let b = rotated(&pipe, &p, "fixed:all:40", 0);
        // A fixed rotation commutes with the linear low-pass: invariant up to rounding.
        assert!(max_rel(&a, &b) < 1e-4, "{}", max_rel(&a, &b));
        // A time-varying one does not (the filter sees the turning): Mg differs, Mn doesn't.
        let c = rotated(&pipe, &p, "random:30", 3);
        assert!(
            a.channel(0)
                .iter()
                .zip(c.channel(0))
                .all(|(x, y)| (x - y).abs() < 1e-3)
        );
        assert!(
            a.channel(1)
                .iter()
                .zip(c.channel(1))
                .any(|(x, y)| (x - y).abs() > 0.1)
        );
    }

    #[test]
    fn madgwick_raw_accel_mode_uses_rotated_gyro() {
        let t = trace(1000, 5);
        let pipe = Pipeline {
            rotation_mode: RotationMode::RawAccel,
            gravity: GravityConfig::Madgwick { beta: 0.05 },
            ..Pipeline::default()
        };
        let p = pipe.prepare(&t).unwrap();
        let a = rotated(&pipe, &p, "none", 0);
        let b = rotated(&pipe, &p, "random:20", 11);
        let rms = (a
            .channel(1)
            .iter()
            .zip(b.channel(1))
            .map(|(x, y)| (x - y).powi(2))
            .sum::<f32>()
            / 1000.0)
            .sqrt();
        // The gyro carries the rotation's rate, so Madgwick follows it: small Mg change
        // (measured 0.25 µT; 3.4 µT when the gyro is rotated without the rotation's rate).
        assert!(rms < 1.0, "Mg rms change {rms} µT");
        // A fixed rotation leaves Madgwick's up-vector equivariant: invariant features.
        let c = rotated(&pipe, &p, "fixed:all:70", 0);
        assert!(max_rel(&a, &c) < 1e-4, "{}", max_rel(&a, &c));
    }

    #[test]
    fn inv_features_of_raw_pipeline_prepared_trace_are_an_error() {
        let t = trace(100, 1);
        let p = raw_pipeline().prepare(&t).unwrap();
        assert!(
            Pipeline::default()
                .features(&p, &RotationSpec::None, 0)
                .is_err()
        );
    }

    #[test]
    fn sequences_are_deterministic_and_per_trace_seeded() {
        let pipe = raw_pipeline();
        let ps: Vec<_> = (0..3)
            .map(|i| pipe.prepare(&trace(300, i)).unwrap())
            .collect();
        let rot: RotationSpec = "random:20".parse().unwrap();
        let a = pipe.sequences(&ps, &rot, 5).unwrap();
        assert_eq!(a, pipe.sequences(&ps, &rot, 5).unwrap());
        assert_ne!(a, pipe.sequences(&ps, &rot, 6).unwrap());
        assert_eq!(
            a.features[1],
            pipe.features(&ps[1], &rot, trace_seed(5, 1)).unwrap()
        );
        assert_eq!(a.trace_ids, vec!["b/0", "b/1", "b/2"]);
        assert_ne!(trace_seed(5, 0), trace_seed(5, 1));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn inv_features_are_invariant_under_any_rotation(
            seed: u64, sigma in 0.0..180.0f64, period in 0.2..3.0f64, axis in 0..4usize, deg in -360.0..360.0f64,
        ) {
            let t = trace(200, seed % 7);
            let pipe = Pipeline::default();
            let p = pipe.prepare(&t).unwrap();
            let base = pipe.features(&p, &RotationSpec::None, 0).unwrap();
            let axis = [crate::rotation::Axis::X, crate::rotation::Axis::Y, crate::rotation::Axis::Z, crate::rotation::Axis::All][axis];
            for rot in [RotationSpec::Random { sigma_deg: sigma, period_s: period }, RotationSpec::Fixed { axis, deg }] {
                let f = pipe.features(&p, &rot, seed).unwrap();
                prop_assert!(max_rel(&base, &f) < 1e-3, "{rot}: {}", max_rel(&base, &f));
            }
        }

        #[test]
        fn raw_accel_mode_is_invariant_under_fixed_rotations(seed: u64, deg in -180.0..180.0f64, axis in 0..4usize, madgwick: bool) {
            let t = trace(300, seed % 7);
            let gravity = if madgwick {
                GravityConfig::Madgwick { beta: 0.041 }
            } else {
                GravityConfig::Butterworth { cutoff_hz: 0.5, zero_phase: false }
            };
            let pipe = Pipeline { rotation_mode: RotationMode::RawAccel, gravity, ..Pipeline::default() };
            let p = pipe.prepare(&t).unwrap();
            let base = pipe.features(&p, &RotationSpec::None, 0).unwrap();
            let axis = [crate::rotation::Axis::X, crate::rotation::Axis::Y, crate::rotation::Axis::Z, crate::rotation::Axis::All][axis];
            let f = pipe.features(&p, &RotationSpec::Fixed { axis, deg }, seed).unwrap();
            prop_assert!(max_rel(&base, &f) < 1e-4, "{}", max_rel(&base, &f));
        }

        #[test]
        fn raw_features_change_under_a_nontrivial_rotation(seed: u64, deg in 5.0..355.0f64, axis in 0..4usize) {
            let t = trace(100, seed % 7);
            let pipe = raw_pipeline();
            let p = pipe.prepare(&t).unwrap();
            let base = pipe.features(&p, &RotationSpec::None, 0).unwrap();
            let axis = [crate::rotation::Axis::X, crate::rotation::Axis::Y, crate::rotation::Axis::Z, crate::rotation::Axis::All][axis];
            let spec = RotationSpec::Fixed { axis, deg };
            // 180° about x, then y, then z composes to the identity: skip near-trivial cases.
            prop_assume!(crate::rotation::rotations(&spec, &[0.0], 0)[0].angle() > 5f64.to_radians());
            let f = pipe.features(&p, &spec, seed).unwrap();
            prop_assert!(max_rel(&base, &f) > 0.01);
            let f = pipe.features(&p, &RotationSpec::Random { sigma_deg: 20.0, period_s: 1.0 }, seed).unwrap();
            prop_assert!(max_rel(&base, &f) > 0.01);
        }

        #[test]
        fn window_count_follows_the_formula(n in 0..2000usize, len in 1..300usize, stride in 1..50usize) {
            let cfg = WindowConfig { len, stride };
            let want = if n < len { 0 } else { (n - len) / stride + 1 };
            prop_assert_eq!(cfg.count(n), want);
            let mut set = SequenceSet::default();
            set.push("a", FeatureMatrix { channels: 1, n_samples: n, data: vec![0.0; n] }, Some(vec![[0.0, 0.0]; n])).unwrap();
            let w = set.windows(cfg, None);
            prop_assert_eq!(w.len(), want);
            prop_assert!(w.iter().all(|r| r.end + 1 >= len && r.end < n));
        }
    }

    /// Throughput of the augmentation hot path; run with
    /// `cargo test --release -p magcore pipeline_throughput -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn pipeline_throughput() {
        let pipe = Pipeline::default();
        let ps: Vec<_> = (0..20)
            .map(|i| pipe.prepare(&trace(50_000, i)).unwrap())
            .collect();
        let samples = 20.0 * 50_000.0;
        let time = |f: &mut dyn FnMut()| {
            let t0 = std::time::Instant::now();
            for _ in 0..5 {
                f();
            }
            t0.elapsed().as_secs_f64() / 5.0
        };
        let none = RotationSpec::None;
        let random: RotationSpec = "random:10".parse().unwrap();
        let mut set = SequenceSet::default();
        let s = time(&mut || set = pipe.sequences(&ps, &none, 1).unwrap());
        eprintln!(
            "inv, no rotation, sequences(): {:.1} M samples/s",
            samples / s / 1e6
        );
        let mut buf = FeatureMatrix {
            channels: 2,
            n_samples: 0,
            data: Vec::new(),
        };
        let s = time(&mut || {
            ps.iter()
                .for_each(|p| pipe.features_into(p, &none, 1, &mut buf).unwrap())
        });
        eprintln!(
            "inv, no rotation, features_into(): {:.1} M samples/s",
            samples / s / 1e6
        );
        let cfg = WindowConfig::default();
        let mut refs = Vec::new();
        let s = time(&mut || refs = set.windows(cfg, None));
        eprintln!("windows(): {} windows in {:.2} ms", refs.len(), s * 1e3);
        let mut inputs = Vec::new();
        let s = time(&mut || {
            for chunk in refs.chunks(64) {
                set.fill_inputs(chunk, cfg.len, &mut inputs);
            }
        });
        eprintln!(
            "fill_inputs(): {:.1} M windows/s ({:.1} M input values/s)",
            refs.len() as f64 / s / 1e6,
            refs.len() as f64 * 400.0 / s / 1e6
        );
        let s = time(&mut || set = pipe.sequences(&ps, &random, 1).unwrap());
        eprintln!(
            "inv, random:10 MagAndGravity: {:.1} M samples/s",
            samples / s / 1e6
        );
        let raw_accel = Pipeline {
            rotation_mode: RotationMode::RawAccel,
            ..pipe
        };
        let s = time(&mut || set = raw_accel.sequences(&ps, &random, 1).unwrap());
        eprintln!(
            "inv, random:10 RawAccel (Butterworth re-estimated): {:.1} M samples/s",
            samples / s / 1e6
        );
        let t0 = std::time::Instant::now();
        let traces: Vec<_> = (0..20).map(|i| trace(50_000, i)).collect();
        let gen_s = t0.elapsed().as_secs_f64();
        let t0 = std::time::Instant::now();
        for t in &traces {
            std::hint::black_box(pipe.prepare(t).unwrap());
        }
        eprintln!(
            "prepare() (validate + zero-phase Butterworth): {:.1} M samples/s (test data gen {gen_s:.2}s)",
            samples / t0.elapsed().as_secs_f64() / 1e6
        );
    }

    #[test]
    fn decimation_averages_blocks_and_keeps_last_positions() {
        let t = trace(503, 3);
        let p1 = Pipeline::default();
        let p5 = Pipeline {
            decimate: 5,
            ..Pipeline::default()
        };
        let prep = p1.prepare(&t).unwrap();
        let full = p1
            .sequences(std::slice::from_ref(&prep), &RotationSpec::None, 0)
            .unwrap();
        let dec = p5
            .sequences(std::slice::from_ref(&prep), &RotationSpec::None, 0)
            .unwrap();
        let (f, g) = (&full.features[0], &dec.features[0]);
        assert_eq!(g.n_samples, 100);
        for c in 0..2 {
            let want: f32 = f.channel(c)[10..15].iter().sum::<f32>() / 5.0;
            assert!((g.channel(c)[2] - want).abs() < 1e-3);
        }
        assert_eq!(
            dec.positions[0].as_ref().unwrap()[2],
            full.positions[0].as_ref().unwrap()[14]
        );
        assert_eq!(p5.source_index(2), 14);
        let bad = Pipeline {
            decimate: 0,
            ..Pipeline::default()
        };
        let err = bad.sequences(&[prep], &RotationSpec::None, 0).unwrap_err();
        assert!(err.to_string().contains("decimate"), "{err}");
    }
}
