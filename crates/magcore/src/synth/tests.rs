//! Whole-simulator tests: preset statistics against docs/synthetic-data-physics.md §10,
//! determinism, inertial consistency, generation time.
use super::*;
use nalgebra::Vector3;

/// Pooled statistics of |B| along the walks of a data set.
struct AlongTrack {
    mean: f64,
    sd: f64,
    corr_len_m: f64,
    metres: f64,
    minutes: f64,
}

fn along_track(data: &SynthData) -> AlongTrack {
    let step = 0.1;
    let mut series: Vec<Vec<f64>> = Vec::new();
    for tr in &data.traces {
        let z = tr.z_m.as_ref().unwrap();
        let pos: Vec<Vector3<f64>> = (0..tr.len())
            .map(|k| Vector3::new(tr.pos_m[k][0], tr.pos_m[k][1], z[k]))
            .collect();
        // Stride-2 Catmull-Rom is within 0.01 µT of the exact field (tested below).
        let mags: Vec<f64> = field_along(&data.field, &pos, 0, 2)
            .iter()
            .map(|b| b.norm())
            .collect();
        let mut d = vec![0.0];
        for k in 1..tr.len() {
            let dd =
                (tr.pos_m[k][0] - tr.pos_m[k - 1][0]).hypot(tr.pos_m[k][1] - tr.pos_m[k - 1][1]);
            d.push(d[k - 1] + dd);
        }
        // Resample on a uniform distance grid.
        let mut out = Vec::new();
        let mut k = 0;
        let mut s = 0.0;
        while s <= d[d.len() - 1] {
            while k + 2 < d.len() && d[k + 1] < s {
                k += 1;
            }
            let span = d[k + 1] - d[k];
            let u = if span > 0.0 {
                ((s - d[k]) / span).clamp(0.0, 1.0)
            } else {
                0.0
            };
            out.push(mags[k] * (1.0 - u) + mags[k + 1] * u);
            s += step;
        }
        series.push(out);
    }
    let all: Vec<f64> = series.iter().flatten().copied().collect();
    let mean = all.iter().sum::<f64>() / all.len() as f64;
    let var = all.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / all.len() as f64;
    let mut corr_len_m = f64::NAN;
    for lag in 1..200 {
        let (mut acc, mut cnt) = (0.0, 0usize);
        for s in &series {
            for i in 0..s.len().saturating_sub(lag) {
                acc += (s[i] - mean) * (s[i + lag] - mean);
                cnt += 1;
            }
        }
        if acc / cnt as f64 / var < (-1.0f64).exp() {
            corr_len_m = lag as f64 * step;
            break;
        }
    }
    let metres = data.traces.iter().map(|t| t.distance_m()).sum();
    let minutes = data.traces.iter().map(|t| t.duration_s()).sum::<f64>() / 60.0;
    AlongTrack {
        mean,
        sd: var.sqrt(),
        corr_len_m,
        metres,
        minutes,
    }
}

fn check_preset(p: Preset) {
    let t0 = std::time::Instant::now();
    let data = generate(&p.config(), p.default_seed()).unwrap();
    let secs = t0.elapsed().as_secs_f64();
    let st = along_track(&data);
    println!(
        "{}: {} walks, {:.1} min, {:.0} m walked, network {:.0} m, {} features, {} dipoles, generated in {:.2} s; \
         |B| mean {:.1} µT, σ {:.2} µT, 1/e length {:.1} m",
        p.name(),
        data.traces.len(),
        st.minutes,
        st.metres,
        data.building.network_length_m(),
        data.field.sizes().0,
        data.field.sizes().1,
        secs,
        st.mean,
        st.sd,
        st.corr_len_m
    );
    assert!((4.0..=9.0).contains(&st.sd), "{}: σ|B| {}", p.name(), st.sd);
    assert!(
        (2.0..=5.5).contains(&st.corr_len_m),
        "{}: correlation length {}",
        p.name(),
        st.corr_len_m
    );
    assert!(
        (st.mean - 52.9).abs() <= 10.0,
        "{}: mean |B| {}",
        p.name(),
        st.mean
    );
    for tr in &data.traces {
        let z = tr.z_m.as_ref().unwrap();
        for (k, xy) in tr.pos_m.iter().enumerate() {
            assert!(
                data.building.contains(*xy),
                "{} walk {}: {xy:?} outside the corridors",
                p.name(),
                tr.meta.trial
            );
            let r = data
                .field
                .min_dipole_distance(Vector3::new(xy[0], xy[1], z[k]));
            assert!(
                r >= 0.3,
                "{} walk {}: {r} m from a dipole",
                p.name(),
                tr.meta.trial
            );
        }
    }
}

#[test]
fn sim_csl_field_statistics_are_credible() {
    check_preset(Preset::SimCsl);
}

#[test]
fn sim_talbot_field_statistics_are_credible() {
    check_preset(Preset::SimTalbot);
}

#[test]
fn sim_loomis_field_statistics_are_credible() {
    check_preset(Preset::SimLoomis);
}

#[test]
fn live_loads_move_between_sessions_and_keep_their_distance() {
    let mut cfg = small_cfg();
    cfg.walks = 4;
    cfg.building.live_loads = 8;
    cfg.building.live_load_sessions = 2;
    let data = generate(&cfg, 21).unwrap();
    assert_eq!(data.field.sessions(), 2);
    assert_eq!(data.building.live_loads.len(), 2);
    let site = data.building.live_loads[0][0];
    let p = Vector3::new(site[0], site[1], 1.1);
    let (b0, b1) = (data.field.b_ut_session(p, 0), data.field.b_ut_session(p, 1));
    assert!(
        (b0 - b1).norm() > 0.05,
        "live load changes the field near its site"
    );
    assert_eq!(
        data.field.b_ut_session(p, 0) - data.field.b_ut(p),
        data.field.b_ut_session(p, 2) - data.field.b_ut(p)
    );
    for tr in &data.traces {
        assert_eq!(tr.meta.live_loads, Some(true));
        let z = tr.z_m.as_ref().unwrap();
        for (k, xy) in tr.pos_m.iter().enumerate() {
            assert!(
                data.field
                    .min_dipole_distance(Vector3::new(xy[0], xy[1], z[k]))
                    >= 0.3
            );
        }
    }
}

fn small_cfg() -> SynthConfig {
    let mut cfg = Preset::SimCsl.config();
    cfg.walks = 3;
    cfg.walk_duration_s = [20.0, 30.0];
    cfg
}

#[test]
fn same_seed_gives_identical_traces_and_different_seed_does_not() {
    let cfg = small_cfg();
    let a = generate(&cfg, 42).unwrap();
    let b = generate(&cfg, 42).unwrap();
    let c = generate(&cfg, 43).unwrap();
    assert_eq!(a.traces, b.traces);
    assert_eq!(a.building, b.building);
    assert_ne!(a.traces[0].mag_ut, c.traces[0].mag_ut);
    assert_ne!(a.building, c.building);
}

#[test]
fn traces_carry_the_documented_metadata() {
    let data = generate(&small_cfg(), 1).unwrap();
    for (i, tr) in data.traces.iter().enumerate() {
        assert_eq!(tr.meta.dataset, "synth");
        assert_eq!(tr.meta.building, "sim-csl");
        assert_eq!(tr.meta.platform, "handheld");
        assert_eq!(tr.meta.trial, i.to_string());
        assert_eq!(tr.rate_hz, 50.0);
        assert!(tr.gyro_rads.is_some() && tr.z_m.is_some() && tr.world_from_device.is_some());
        assert!((20.0..=30.0).contains(&tr.duration_s()));
    }
}

#[test]
fn interpolated_field_matches_the_exact_field_along_a_walk() {
    let mut cfg = small_cfg();
    cfg.field_eval_stride = 1;
    let data = generate(&cfg, 12).unwrap();
    let tr = &data.traces[0];
    let z = tr.z_m.as_ref().unwrap();
    let pos: Vec<Vector3<f64>> = (0..tr.len())
        .map(|k| Vector3::new(tr.pos_m[k][0], tr.pos_m[k][1], z[k]))
        .collect();
    let exact = field_along(&data.field, &pos, 0, 1);
    let interp = field_along(&data.field, &pos, 0, 2);
    let worst = exact
        .iter()
        .zip(&interp)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    println!("stride-2 interpolation error: max {worst:.4} µT");
    assert!(worst < 0.05, "interpolation error {worst} µT");
}

#[test]
fn ideal_magnetometer_is_the_field_rotated_into_the_device() {
    let mut cfg = small_cfg();
    cfg.ideal_sensors = true;
    cfg.field_eval_stride = 1;
    let data = generate(&cfg, 8).unwrap();
    let tr = &data.traces[1];
    let (z, q) = (
        tr.z_m.as_ref().unwrap(),
        tr.world_from_device.as_ref().unwrap(),
    );
    for k in (0..tr.len()).step_by(37) {
        let b = data
            .field
            .b_ut(Vector3::new(tr.pos_m[k][0], tr.pos_m[k][1], z[k]));
        assert!((q[k] * tr.mag_ut[k] - b).norm() < 1e-9);
    }
}

/// Causal 2nd-order Butterworth low-pass (bilinear transform), one axis.
struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
    x: [f64; 2],
    y: [f64; 2],
}

impl Biquad {
    fn lowpass(fc: f64, fs: f64, x0: f64) -> Biquad {
        let k = (std::f64::consts::PI * fc / fs).tan();
        let norm = 1.0 / (1.0 + std::f64::consts::SQRT_2 * k + k * k);
        let b0 = k * k * norm;
        let a1 = 2.0 * (k * k - 1.0) * norm;
        let a2 = (1.0 - std::f64::consts::SQRT_2 * k + k * k) * norm;
        Biquad {
            b: [b0, 2.0 * b0, b0],
            a: [a1, a2],
            x: [x0; 2],
            y: [x0; 2],
        }
    }
    fn step(&mut self, x: f64) -> f64 {
        let y = self.b[0] * x + self.b[1] * self.x[0] + self.b[2] * self.x[1]
            - self.a[0] * self.y[0]
            - self.a[1] * self.y[1];
        self.x = [x, self.x[0]];
        self.y = [y, self.y[0]];
        y
    }
}

#[test]
fn low_passed_accelerometer_tracks_the_true_up_within_a_few_degrees() {
    let mut cfg = small_cfg();
    cfg.walks = 4;
    cfg.walk_duration_s = [60.0, 60.0];
    let data = generate(&cfg, 77).unwrap();
    let (mut sq, mut n) = (0.0, 0usize);
    for tr in &data.traces {
        let a0 = tr.acc_ms2[0];
        let mut f: Vec<Biquad> = (0..3).map(|i| Biquad::lowpass(1.0, 50.0, a0[i])).collect();
        let q = tr.world_from_device.as_ref().unwrap();
        for (k, (a, qk)) in tr.acc_ms2.iter().zip(q).enumerate() {
            let lp = Vector3::new(f[0].step(a.x), f[1].step(a.y), f[2].step(a.z));
            if k >= 250 {
                let up = qk.inverse_transform_vector(&Vector3::z());
                let err = lp.normalize().dot(&up).clamp(-1.0, 1.0).acos().to_degrees();
                sq += err * err;
                n += 1;
            }
        }
    }
    let rms = (sq / n as f64).sqrt();
    println!("tilt error of a 1 Hz Butterworth on the accelerometer: {rms:.2}° rms");
    assert!((0.5..8.0).contains(&rms), "tilt rms {rms}°");
}

#[test]
fn inertial_magnitudes_look_like_a_hand_held_phone() {
    let data = generate(&small_cfg(), 3).unwrap();
    let tr = &data.traces[0];
    let q = tr.world_from_device.as_ref().unwrap();
    let (mut v2, mut h2, mut n) = (0.0, 0.0, 0);
    for (qk, a) in q.iter().zip(&tr.acc_ms2).skip(250) {
        let fw = qk * a;
        v2 += (fw.z - 9.81).powi(2);
        h2 += fw.x * fw.x + fw.y * fw.y;
        n += 1;
    }
    let (v, h) = ((v2 / n as f64).sqrt(), (h2 / n as f64).sqrt());
    println!("vertical specific force rms {v:.2} m/s², horizontal {h:.2} m/s²");
    assert!((1.5..5.0).contains(&v), "vertical rms {v}");
    assert!((0.2..2.0).contains(&h), "horizontal rms {h}");
}
