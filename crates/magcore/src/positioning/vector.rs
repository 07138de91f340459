//! The full magnetic vector as map channels: the magnetometer rotated into the world frame
//! of the trace's attitude (x, y horizontal in the heading frame of
//! [`crate::positioning::pdr::headings`], z up), and from there into the map frame by a
//! rotation about the vertical (the heading offset, map heading minus PDR heading).
//!
//! The vertical component is the invariant `M·ĝ`; the horizontal pair is known only up to
//! the heading, which is why the particle filter carries the heading offset in its state and
//! rotates each observation by its own offset ([`rotate_about_up`]). A trace without an
//! attitude has no world frame: [`world_field`] returns `None` and the caller falls back to
//! the rotation invariants ([`crate::positioning::magmap::map_features`]).
//!
//! ```
//! use magcore::positioning::vector::rotate_about_up;
//! let v = rotate_about_up([1.0, 0.0, -40.0], std::f64::consts::FRAC_PI_2);
//! assert!(v[0].abs() < 1e-12 && (v[1] - 1.0).abs() < 1e-12 && v[2] == -40.0);
//! ```
use nalgebra::Vector3;

use crate::trace::Trace;

/// The magnetometer of every sample in the attitude's world frame, µT; `None` without an
/// attitude ([`Trace::world_from_device`]) or when its length disagrees with the samples.
pub fn world_field(trace: &Trace) -> Option<Vec<[f64; 3]>> {
    let q = trace.world_from_device.as_ref()?;
    if q.len() != trace.mag_ut.len() {
        return None;
    }
    Some(
        q.iter()
            .zip(&trace.mag_ut)
            .map(|(r, m)| {
                let w: Vector3<f64> = r.transform_vector(m);
                [w.x, w.y, w.z]
            })
            .collect(),
    )
}

/// `v` rotated by `angle_rad` about the vertical (counter-clockwise seen from above).
#[inline]
pub fn rotate_about_up(v: [f64; 3], angle_rad: f64) -> [f64; 3] {
    let (s, c) = angle_rad.sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]
}

/// The map-frame channels `[Bx, By, Bz]` of every sample, `world` rotated by `offset_rad`
/// (the trace's map heading minus its PDR heading), as map rows.
pub fn map_frame_field(world: &[[f64; 3]], offset_rad: f64) -> Vec<Vec<f64>> {
    world
        .iter()
        .map(|v| rotate_about_up(*v, offset_rad).to_vec())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    #[test]
    fn world_field_undoes_the_device_attitude() {
        let q = UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1);
        let world = Vector3::new(0.0, 20.0, -40.0);
        let mut t = Trace {
            meta: Default::default(),
            rate_hz: 50.0,
            t_s: (0..5).map(|i| i as f64 / 50.0).collect(),
            mag_ut: vec![q.inverse_transform_vector(&world); 5],
            acc_ms2: vec![Vector3::z() * 9.81; 5],
            gyro_rads: None,
            pos_m: Some(vec![[0.0, 0.0]; 5]),
            z_m: None,
            world_from_device: Some(vec![q; 5]),
        };
        let w = world_field(&t).unwrap();
        assert!((w[2][1] - 20.0).abs() < 1e-9 && (w[2][2] + 40.0).abs() < 1e-9);
        t.world_from_device = None;
        assert!(world_field(&t).is_none());
    }

    #[test]
    fn map_frame_rotation_keeps_the_norm_and_the_vertical() {
        let rows = map_frame_field(&[[3.0, 4.0, -1.0]], 2.0);
        let r = &rows[0];
        assert!(((r[0] * r[0] + r[1] * r[1]).sqrt() - 5.0).abs() < 1e-12);
        assert_eq!(r[2], -1.0);
    }
}
