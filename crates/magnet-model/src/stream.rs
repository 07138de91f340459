//! Streaming localization: [`StreamLocator`] takes timestamped sensor samples one at a time,
//! at whatever rate the phone delivers them (or jittered), and yields a [`Fix`] every
//! `every` samples of the model's clock once a full window is in.
//!
//! The samples are resampled to the model's rate (50 Hz, [`magcore::trace::DEFAULT_RATE_HZ`],
//! the rate every reader resamples to) by [`StreamResampler`]: the uniform clock and linear
//! interpolation of the offline readers, one sample at a time. Features come from
//! [`StreamFeatures`], the streaming form of the pipeline's kernel: gravity is the pipeline's
//! causal variant (a zero-phase Butterworth becomes the causal Butterworth of the same
//! cutoff; Madgwick is causal already), so the first seconds differ slightly from the
//! offline [`Localizer::locate`].
//!
//! Time must increase: a sample whose time repeats or goes backwards is an error (and is not
//! taken; the stream goes on with the next good one). **Across a gap** longer than
//! [`magcore::resample::DEFAULT_MAX_GAP_S`] (0.2 s, the offline readers' limit) nothing is
//! interpolated: the stream starts over after it, as the offline path splits a recording into
//! two there: the gravity filter and the window restart, so the next fix comes a full window
//! (4 s for W = 200 at 50 Hz) after the gap; [`StreamLocator::gaps`] counts them.
use std::collections::VecDeque;

use magcore::features::{ImuSample, StreamFeatures};
use magcore::resample::{Continuity, DEFAULT_MAX_GAP_S, StreamResampler};
use magcore::trace::DEFAULT_RATE_HZ;

use crate::error::{ModelError, Result};
use crate::localizer::{Fix, Localizer};

/// One resampled sample: magnetometer, accelerometer, gyroscope (zeros without one).
type Tick = (f64, [f64; 9]);

/// Streaming localization over a [`Localizer`] (see the module documentation).
///
/// ```
/// # use burn::prelude::Device;
/// # use magcore::{normalize::Normalizer, pipeline::Pipeline, WindowConfig};
/// # use magnet_model::{artifact::ArtifactConfig, Arch, ConvLayer, Localizer};
/// # let layers = [ConvLayer { filters: 4, kernel: 3, dilation: 1 }];
/// # let network = Arch::S.network(2, Some(&layers)).unwrap();
/// # let normalizer = Normalizer { feat_mean: vec![0.0; 2], feat_std: vec![1.0; 2],
/// #     pos_mean: [0.0; 2], pos_std: [1.0; 2] };
/// # let cfg = ArtifactConfig { arch: Arch::S, in_channels: 2, network: network.clone(),
/// #     pipeline: Pipeline::default(), window: WindowConfig { len: 16, stride: 4 }, normalizer };
/// # let loc = Localizer::from_parts(cfg, network.init_seeded(&Device::flex(), 3)).unwrap();
/// use magcore::features::ImuSample;
/// use magnet_model::stream::StreamLocator;
/// let mut stream = StreamLocator::new(&loc, 50).unwrap(); // a fix every second
/// let mut fixes = Vec::new();
/// for k in 0..1000 {
///     let t = k as f64 / 100.0; // a phone at 100 Hz
///     let sample = ImuSample {
///         t_s: t,
///         mag_ut: [20.0 + t.sin(), 5.0, -45.0],
///         acc_ms2: [0.0, 0.0, 9.81],
///         gyro_rads: None,
///     };
///     fixes.extend_from_slice(stream.push(&sample).unwrap());
/// }
/// // 10 s at 50 Hz: the first window of W = 16 samples, then one fix per 50 samples.
/// assert_eq!(fixes.len(), 10);
/// assert!(fixes.windows(2).all(|f| (f[1].t_s - f[0].t_s - 1.0).abs() < 1e-9));
/// ```
#[derive(Debug, Clone)]
pub struct StreamLocator {
    loc: Localizer,
    features: StreamFeatures,
    resampler: StreamResampler<9>,
    every: usize,
    channels: Vec<VecDeque<f32>>,
    since_last: usize,
    /// Whether the samples carry a gyroscope (set by the first sample).
    gyro: Option<bool>,
    gaps: usize,
    /// The latest (decimated) feature sample.
    features_out: Vec<f32>,
    buf: Vec<f32>,
    ticks: Vec<Tick>,
    fixes: Vec<Fix>,
    /// One-window workspace (MagNet with the dilated kernel, no uncertainty head): no
    /// allocation per position.
    plan: Option<crate::dilated::plan::MagNetPlan>,
}

impl StreamLocator {
    /// A stream over `loc`'s model yielding a fix every `every` samples of its 50 Hz clock.
    pub fn new(loc: &Localizer, every: usize) -> Result<StreamLocator> {
        if every == 0 {
            return Err(ModelError::config("every", "must be at least 1"));
        }
        let w = loc.window().len;
        Ok(StreamLocator {
            loc: loc.clone(),
            features: Self::stream_features(loc)?,
            resampler: StreamResampler::new(DEFAULT_RATE_HZ, DEFAULT_MAX_GAP_S)?,
            every,
            channels: vec![VecDeque::with_capacity(w + 1); loc.channels()],
            since_last: 0,
            gyro: None,
            gaps: 0,
            features_out: vec![0.0; loc.channels()],
            buf: Vec::with_capacity(w * loc.channels()),
            ticks: Vec::new(),
            fixes: Vec::new(),
            plan: loc.uncertainty().is_none().then(|| loc.plan()).flatten(),
        })
    }

    /// The streaming features of `loc`'s pipeline on the model's clock.
    fn stream_features(loc: &Localizer) -> Result<StreamFeatures> {
        let p = loc.pipeline();
        Ok(StreamFeatures::new(
            p.features,
            &p.gravity,
            DEFAULT_RATE_HZ,
            p.decimate.max(1),
        )?)
    }

    /// Gaps the stream started over after (see the module documentation).
    pub fn gaps(&self) -> usize {
        self.gaps
    }

    /// Feeds one sample (the gyroscope is needed when the pipeline uses Madgwick, and must
    /// be given in every sample or in none). Returns the fixes that fell due, usually none
    /// or one (several when samples come slower than the clock and `every` is small).
    pub fn push(&mut self, sample: &ImuSample) -> Result<&[Fix]> {
        let has_gyro = sample.gyro_rads.is_some();
        if *self.gyro.get_or_insert(has_gyro) != has_gyro {
            return Err(ModelError::Input(format!(
                "the sample at {} s {} a gyroscope reading and the first did not: give it in \
                 every sample or in none",
                sample.t_s,
                if has_gyro { "has" } else { "lacks" }
            )));
        }
        let [m, a, g] = [
            sample.mag_ut,
            sample.acc_ms2,
            sample.gyro_rads.unwrap_or_default(),
        ];
        let v = [m[0], m[1], m[2], a[0], a[1], a[2], g[0], g[1], g[2]];
        self.fixes.clear();
        let mut ticks = std::mem::take(&mut self.ticks);
        ticks.clear();
        let pushed = self.resampler.push(sample.t_s, v, &mut ticks);
        let run = pushed.map_err(ModelError::from).and_then(|c| {
            if c == Continuity::Gap {
                self.restart()?;
            }
            ticks.iter().try_for_each(|t| self.tick(t, has_gyro))
        });
        self.ticks = ticks;
        run?;
        Ok(&self.fixes)
    }

    /// Starts over after a gap: fresh gravity filter and an empty window.
    fn restart(&mut self) -> Result<()> {
        self.gaps += 1;
        self.features = Self::stream_features(&self.loc)?;
        self.channels.iter_mut().for_each(VecDeque::clear);
        self.since_last = 0;
        Ok(())
    }

    /// One sample of the model's clock: features, window, and a fix when one is due.
    fn tick(&mut self, &(t_s, v): &Tick, has_gyro: bool) -> Result<()> {
        let sample = ImuSample {
            t_s,
            mag_ut: [v[0], v[1], v[2]],
            acc_ms2: [v[3], v[4], v[5]],
            gyro_rads: has_gyro.then_some([v[6], v[7], v[8]]),
        };
        self.since_last += 1;
        let complete = self
            .features
            .push(&sample, &mut self.features_out)
            .map_err(|e| match e {
                magcore::Error::Data { message, .. } => ModelError::Input(message),
                other => other.into(),
            })?;
        if !complete {
            return Ok(());
        }
        let w = self.loc.window().len;
        for (ch, v) in self.channels.iter_mut().zip(&self.features_out) {
            if ch.len() == w {
                ch.pop_front();
            }
            ch.push_back(*v);
        }
        if self.channels[0].len() < w || self.since_last < self.every {
            return Ok(());
        }
        self.since_last = 0;
        self.buf.clear();
        for ch in &self.channels {
            self.buf.extend(ch.iter());
        }
        let fix = self.locate_window(t_s)?;
        self.fixes.push(fix);
        Ok(())
    }

    /// The fix of the window in `buf`, ending at `t_s`.
    fn locate_window(&mut self, t_s: f64) -> Result<Fix> {
        if let Some(plan) = self.plan.as_mut() {
            self.loc.normalize(&mut self.buf);
            let y = plan.forward(&self.buf);
            return Ok(Fix {
                t_s,
                pos_m: self.loc.normalizer().target_to_pos(y),
                cov_m2: None,
            });
        }
        let fix = match self.loc.uncertainty() {
            Some(head) => {
                let mut out = Vec::with_capacity(1);
                self.loc
                    .run_normalizing_estimates(head, &mut self.buf, 1, &mut out)?;
                out.first().map(|e| Fix::from_estimate(t_s, e))
            }
            None => {
                let mut out = Vec::with_capacity(1);
                self.loc.run_normalizing(&mut self.buf, 1, &mut out)?;
                out.first().map(|&pos_m| Fix {
                    t_s,
                    pos_m,
                    cov_m2: None,
                })
            }
        };
        fix.ok_or_else(|| ModelError::Input("the network gave no output".into()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::{model, saved, trace};
    use magcore::features::FeatureSet;
    use magcore::trace::Trace;

    fn sample(t: &Trace, i: usize) -> ImuSample {
        let v = |x: &[f64]| [x[0], x[1], x[2]];
        ImuSample {
            t_s: t.t_s[i],
            mag_ut: v(t.mag_ut[i].as_slice()),
            acc_ms2: v(t.acc_ms2[i].as_slice()),
            gyro_rads: None,
        }
    }

    /// Pushes every sample of `t` into a stream over `loc` yielding every `every` samples.
    fn stream_all(loc: &Localizer, t: &Trace, every: usize) -> Vec<(f64, [f64; 2])> {
        let mut s = StreamLocator::new(loc, every).unwrap();
        let mut out = Vec::new();
        for i in 0..t.len() {
            out.extend(
                s.push(&sample(t, i))
                    .unwrap()
                    .iter()
                    .map(|f| (f.t_s, f.pos_m)),
            );
        }
        out
    }

    fn assert_same_positions(a: &[(f64, [f64; 2])], b: &[(f64, [f64; 2])], tol: f64, what: &str) {
        assert_eq!(a.len(), b.len(), "{what}");
        for (a, b) in a.iter().zip(b) {
            assert!((a.0 - b.0).abs() < 1e-9, "{what}: {} vs {}", a.0, b.0);
            assert!(
                (a.1[0] - b.1[0]).abs() < tol && (a.1[1] - b.1[1]).abs() < tol,
                "{what}: {a:?} vs {b:?}"
            );
        }
    }

    #[test]
    fn stream_matches_offline_when_gravity_is_steady() {
        for features in [FeatureSet::Raw, FeatureSet::Inv] {
            let (_d, loc) = saved(features);
            let t = trace(120);
            let offline = loc.locate(&t, 10).unwrap();
            assert_same_positions(&stream_all(&loc, &t, 10), &offline, 1e-4, features.name());
        }
    }

    #[test]
    fn decimated_stream_matches_offline_and_times_are_block_ends() {
        for features in [FeatureSet::Raw, FeatureSet::Inv] {
            let (mut cfg, net) = model(features);
            cfg.pipeline.decimate = 3;
            let loc = Localizer::from_parts(cfg, net).unwrap();
            let t = trace(360);
            let offline = loc.locate(&t, 2).unwrap();
            assert!(!offline.is_empty());
            let w = loc.window().len;
            assert_eq!(offline[0].0, t.t_s[3 * (w - 1) + 2]);
            assert_same_positions(&stream_all(&loc, &t, 6), &offline, 1e-4, features.name());
        }
    }

    /// The same smooth motion recorded at 100 Hz, at 50 Hz and at a jittered ~70 Hz.
    fn recorded(rate_hz: f64, jitter: f64) -> Trace {
        let mut t = trace(1);
        let (mut ts, mut k) = (Vec::new(), 0u64);
        loop {
            let wobble = jitter * (((k * 7919) % 11) as f64 / 11.0 - 0.5);
            let s = (k as f64 + wobble) / rate_hz;
            if s > 12.0 {
                break;
            }
            ts.push(s.max(0.0));
            k += 1;
        }
        let field = |s: f64| {
            [
                20.0 + 3.0 * (0.7 * s).sin(),
                5.0 * (0.3 * s).cos(),
                -45.0 + s,
            ]
        };
        t.mag_ut = ts.iter().map(|&s| field(s).into()).collect();
        t.acc_ms2 = vec![[0.0, 0.0, 9.81].into(); ts.len()];
        t.pos_m = None;
        t.t_s = ts;
        t
    }

    #[test]
    fn any_input_rate_gives_the_fixes_of_the_models_clock() {
        let (_d, loc) = saved(FeatureSet::Raw);
        let at50 = stream_all(&loc, &recorded(50.0, 0.0), 25);
        assert!(at50.len() > 15, "{}", at50.len());
        // 100 Hz: the 50 Hz clock falls on every second sample.
        let at100 = stream_all(&loc, &recorded(100.0, 0.0), 25);
        assert_same_positions(&at100, &at50, 1e-4, "100 Hz");
        // Jittered ~70 Hz: interpolated on the same clock, so the fixes are close (the
        // field moves little between samples) though not equal.
        let jittered = stream_all(&loc, &recorded(70.0, 0.4), 25);
        assert_same_positions(&jittered, &at50, 0.05, "70 Hz jittered");
    }

    #[test]
    fn time_going_backwards_is_an_error_and_a_gap_starts_over() {
        let (_d, loc) = saved(FeatureSet::Inv);
        let t = recorded(50.0, 0.0);
        let mut s = StreamLocator::new(&loc, 10).unwrap();
        for i in 0..100 {
            s.push(&sample(&t, i)).unwrap();
        }
        let e = s.push(&sample(&t, 50)).unwrap_err().to_string();
        assert!(e.contains("time went backwards"), "{e}");
        // The bad sample was not taken: the stream goes on.
        assert!(s.push(&sample(&t, 100)).is_ok());
        // One second of silence: the window starts over, no fix for W - 1 samples.
        let mut late = sample(&t, 101);
        late.t_s += 1.0;
        assert!(s.push(&late).unwrap().is_empty());
        assert_eq!(s.gaps(), 1);
        let mut first_after = None;
        for k in 1..200 {
            let mut x = sample(&t, 101 + k);
            x.t_s += 1.0;
            if !s.push(&x).unwrap().is_empty() && first_after.is_none() {
                first_after = Some(k);
            }
        }
        let w = loc.window().len;
        assert!(
            first_after.is_some_and(|k| k + 1 >= w),
            "{first_after:?} (W = {w})"
        );
        let mut g = sample(&t, 400);
        g.t_s = 100.0;
        g.gyro_rads = Some([0.0; 3]);
        let e = s.push(&g).unwrap_err().to_string();
        assert!(e.contains("gyroscope"), "{e}");
    }
}
