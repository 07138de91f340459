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
            .map(|k| {
                Vector3::new(
                    tr.pos_m.as_ref().unwrap()[k][0],
                    tr.pos_m.as_ref().unwrap()[k][1],
                    z[k],
                )
            })
            .collect();
        // Stride-2 Catmull-Rom is within 0.01 µT of the exact field (tested below).
        let mags: Vec<f64> = field_along(&data.field, &pos, Some(0), 2)
            .iter()
            .map(|b| b.norm())
            .collect();
        let mut d = vec![0.0];
        for k in 1..tr.len() {
            let dd = (tr.pos_m.as_ref().unwrap()[k][0] - tr.pos_m.as_ref().unwrap()[k - 1][0])
                .hypot(tr.pos_m.as_ref().unwrap()[k][1] - tr.pos_m.as_ref().unwrap()[k - 1][1]);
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
    let metres = data.traces.iter().filter_map(|t| t.distance_m()).sum();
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
        for (k, xy) in tr.pos_m.iter().flatten().enumerate() {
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
        for (k, xy) in tr.pos_m.iter().flatten().enumerate() {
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
        assert_eq!(tr.meta.dataset, crate::trace::DatasetKind::Synth);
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
        .map(|k| {
            Vector3::new(
                tr.pos_m.as_ref().unwrap()[k][0],
                tr.pos_m.as_ref().unwrap()[k][1],
                z[k],
            )
        })
        .collect();
    let exact = field_along(&data.field, &pos, Some(0), 1);
    let interp = field_along(&data.field, &pos, Some(0), 2);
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
        let b = data.field.b_ut(Vector3::new(
            tr.pos_m.as_ref().unwrap()[k][0],
            tr.pos_m.as_ref().unwrap()[k][1],
            z[k],
        ));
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

/// A small survey of the `sim-csl-paths` building: short paths, few minutes.
fn small_survey() -> SynthConfig {
    small_survey_of(Preset::SimCslPaths)
}

fn small_survey_of(preset: Preset) -> SynthConfig {
    let mut cfg = preset.config();
    cfg.survey = Some(SurveyParams {
        minutes: 3.0,
        path_length_m: [20.0, 30.0],
        ..SurveyParams::default()
    });
    cfg
}

fn survey_of(cfg: &SynthConfig) -> &SurveyParams {
    cfg.survey.as_ref().expect("a survey config")
}

#[test]
fn survey_twins_have_their_random_route_twins_building_and_field() {
    for p in Preset::ALL {
        let (a, b) = (p.config(), p.random_route_twin().config());
        let seed = p.default_seed();
        assert_eq!(seed, p.random_route_twin().default_seed());
        let ba = Building::generate(&b.name, &a.building, &mut stream(seed, 1)).unwrap();
        let bb = Building::generate(&b.name, &b.building, &mut stream(seed, 1)).unwrap();
        assert_eq!(ba, bb, "{p}");
        let fa = Field::new(&a.field, &ba, &mut stream(seed, 2)).unwrap();
        let fb = Field::new(&b.field, &bb, &mut stream(seed, 2)).unwrap();
        let q = Vector3::new(ba.nodes[0][0], ba.nodes[0][1], 1.1);
        assert_eq!(fa.b_ut(q), fb.b_ut(q), "{p}");
    }
}

#[test]
fn survey_walks_every_path_both_ways_in_several_trials() {
    let cfg = small_survey();
    let data = generate(&cfg, 3).unwrap();
    let mut groups: std::collections::BTreeMap<(usize, bool), Vec<&Trace>> = Default::default();
    for tr in &data.traces {
        let t = SurveyTrial::parse(&tr.meta.trial).expect("survey trial names");
        groups.entry((t.path, t.reverse)).or_default().push(tr);
    }
    let paths = groups.keys().map(|k| k.0).max().unwrap() + 1;
    assert!(paths >= 2, "{paths} paths");
    for path in 0..paths {
        let (fwd, rev) = (&groups[&(path, false)], &groups[&(path, true)]);
        assert_eq!(fwd.len(), rev.len());
        assert!(fwd.len() >= survey_of(&cfg).min_trials);
        // The reverse walk ends where the forward walk started (within the corridor).
        let (start, end) = (
            fwd[0].pos_m.as_ref().unwrap()[0],
            *rev[0].pos_m.as_ref().unwrap().last().unwrap(),
        );
        let width = data.building.min_width_m();
        assert!(
            (start[0] - end[0]).hypot(start[1] - end[1]) < width,
            "path {path}"
        );
        // Every trial of one path and direction walks the same way: the start points agree.
        for tr in fwd.iter() {
            let p = tr.pos_m.as_ref().unwrap()[0];
            assert!((p[0] - start[0]).hypot(p[1] - start[1]) < width);
        }
    }
    for tr in &data.traces {
        tr.validate().unwrap();
        let z = tr.z_m.as_ref().unwrap();
        for (k, xy) in tr.pos_m.iter().flatten().enumerate() {
            assert!(data.building.contains(*xy), "{}: {xy:?}", tr.meta.trial);
            let r = data
                .field
                .min_dipole_distance(Vector3::new(xy[0], xy[1], z[k]));
            assert!(r >= 0.3, "{}: {r} m from a dipole", tr.meta.trial);
        }
    }
}

/// The mean magnetometer residual against the true field in the device frame: the hard iron
/// when there is no soft iron.
fn hard_iron(data: &SynthData, tr: &Trace) -> Vector3<f64> {
    let q = tr.world_from_device.as_ref().unwrap();
    let z = tr.z_m.as_ref().unwrap();
    let mut sum = Vector3::zeros();
    for k in 0..tr.len() {
        let p = Vector3::new(
            tr.pos_m.as_ref().unwrap()[k][0],
            tr.pos_m.as_ref().unwrap()[k][1],
            z[k],
        );
        sum += tr.mag_ut[k] - q[k].inverse_transform_vector(&data.field.b_ut(p));
    }
    sum / tr.len() as f64
}

#[test]
fn sensor_errors_are_constant_per_device_and_differ_between_devices() {
    let mut cfg = small_survey();
    cfg.sensor.mag.soft_iron_sd = 0.0;
    let data = generate(&cfg, 4).unwrap();
    let mut by_device: std::collections::BTreeMap<String, Vec<Vector3<f64>>> = Default::default();
    for tr in &data.traces {
        let device = tr.meta.device.clone().unwrap();
        by_device
            .entry(device)
            .or_default()
            .push(hard_iron(&data, tr));
    }
    assert_eq!(by_device.len(), survey_of(&cfg).devices);
    // The mean of about 1000 samples of noise σ and quantization step lsb.
    let mag = &cfg.sensor.mag;
    let tol = 6.0 * (mag.noise_ut + mag.lsb_ut) / 1000f64.sqrt();
    let firsts: Vec<Vector3<f64>> = by_device.values().map(|v| v[0]).collect();
    for (device, v) in &by_device {
        for h in v {
            assert!((h - v[0]).amax() < tol, "{device}: {h:?} vs {:?}", v[0]);
        }
    }
    for i in 0..firsts.len() {
        for j in 0..i {
            assert!(
                (firsts[i] - firsts[j]).amax() > tol,
                "devices {i} and {j} alike"
            );
        }
    }
}

/// Pitch and roll (degrees) of the phone from 2-s means of its accelerometer (the gravity
/// direction in the device frame: screen up, y up the screen).
fn tilts_from_accelerometer(data: &SynthData) -> (Vec<f64>, Vec<f64>) {
    let (mut pitch, mut roll) = (Vec::new(), Vec::new());
    for tr in &data.traces {
        for block in tr.acc_ms2.chunks_exact(100) {
            let g: Vector3<f64> = block.iter().sum::<Vector3<f64>>() / block.len() as f64;
            pitch.push(g.y.atan2(g.z).to_degrees());
            roll.push((-g.x).atan2(g.y.hypot(g.z)).to_degrees());
        }
    }
    (pitch, roll)
}

fn sd(v: &[f64]) -> f64 {
    let m = v.iter().sum::<f64>() / v.len() as f64;
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
}

#[test]
fn hand_held_pitch_and_roll_vary_by_tens_of_degrees() {
    let cfg = small_survey_of(Preset::SimCslPathsHandheld);
    let hh = &cfg.walk.hand_held;
    let (pitch, roll) = tilts_from_accelerometer(&generate(&cfg, 5).unwrap());
    let mean = pitch.iter().sum::<f64>() / pitch.len() as f64;
    let expected_pitch_sd = hh.pitch_walk_sd_deg.hypot(hh.pitch_drift_sd_deg);
    let expected_roll_sd = hh.roll_walk_sd_deg.hypot(hh.roll_drift_sd_deg);
    println!(
        "pitch mean {mean:.1}°, sd {:.1}°; roll sd {:.1}°",
        sd(&pitch),
        sd(&roll)
    );
    assert!(
        (mean - hh.pitch_mean_deg).abs() < expected_pitch_sd,
        "pitch mean {mean}"
    );
    assert!(
        sd(&pitch) > 0.5 * expected_pitch_sd,
        "pitch sd {}",
        sd(&pitch)
    );
    assert!(sd(&roll) > 0.5 * expected_roll_sd, "roll sd {}", sd(&roll));
    // Far more than the survey-flat pose of the random-route buildings.
    let (flat_pitch, flat_roll) = tilts_from_accelerometer(&generate(&small_cfg(), 5).unwrap());
    assert!(sd(&pitch) > 3.0 * sd(&flat_pitch) && sd(&roll) > 3.0 * sd(&flat_roll));
}

#[test]
fn same_seed_gives_the_same_survey_and_another_seed_does_not() {
    let cfg = small_survey();
    let (a, b, c) = (
        generate(&cfg, 8).unwrap(),
        generate(&cfg, 8).unwrap(),
        generate(&cfg, 9).unwrap(),
    );
    assert_eq!(a.traces, b.traces);
    assert_ne!(a.traces[0].mag_ut, c.traces[0].mag_ut);
}

#[test]
fn live_load_trials_are_the_configured_share_and_flagged() {
    let mut cfg = small_survey();
    cfg.building.live_loads = 4;
    cfg.building.live_load_sessions = 2;
    let share = 0.34;
    cfg.survey.as_mut().unwrap().live_load_share = share;
    let data = generate(&cfg, 6).unwrap();
    let live = data
        .traces
        .iter()
        .filter(|t| t.meta.live_loads == Some(true))
        .count();
    let n = data.traces.len() as f64;
    assert!(
        live > 0 && ((live as f64 / n) - share).abs() < 0.2,
        "{live} of {n}"
    );
    let static_cfg = small_survey();
    let none = generate(&static_cfg, 6).unwrap();
    assert!(none.traces.iter().all(|t| t.meta.live_loads == Some(false)));
}
