//! The simulator's random draws, in one place: the generator ([`SimRng`]), independent
//! streams of one seed, and the few distributions every part draws from.
//!
//! Written by hand rather than with `rand_distr::Uniform` and friends on purpose: each draw's
//! formula is part of a generated building's bit-exact identity (the data fingerprints in
//! committed sweeps and run directories), and `Uniform`'s sampling algorithm differs from
//! `a + (b - a)·u`.
use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

/// The random generator used throughout the simulator (seeded with `seed_from_u64`).
pub type SimRng = rand_pcg::Pcg64Mcg;

/// Independent RNG stream `k` of `seed`.
pub(crate) fn stream(seed: u64, k: u64) -> SimRng {
    SimRng::seed_from_u64(seed ^ k.wrapping_mul(0x9E37_79B9_7F4A_7C15).rotate_left(17))
}

/// A standard normal draw.
pub(super) fn gauss(rng: &mut SimRng) -> f64 {
    StandardNormal.sample(rng)
}

/// Three standard normal draws, x then y then z.
pub(super) fn gauss3(rng: &mut SimRng) -> Vector3<f64> {
    let mut g = || gauss(rng);
    Vector3::new(g(), g(), g())
}

/// A uniform draw on `[r[0], r[1])`.
pub(super) fn uniform(rng: &mut SimRng, r: [f64; 2]) -> f64 {
    r[0] + (r[1] - r[0]) * rng.random::<f64>()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_of_one_seed_differ_and_repeat() {
        let draw = |k| stream(7, k).random::<u64>();
        assert_eq!(draw(1), draw(1));
        assert_ne!(draw(1), draw(2));
    }

    #[test]
    fn uniform_stays_in_its_range_and_gauss3_draws_in_axis_order() {
        let mut rng = stream(3, 0);
        for _ in 0..1000 {
            let u = uniform(&mut rng, [-2.0, 5.0]);
            assert!((-2.0..5.0).contains(&u), "{u}");
        }
        let (mut a, mut b) = (stream(4, 0), stream(4, 0));
        let v = gauss3(&mut a);
        assert_eq!(
            [v.x, v.y, v.z],
            [gauss(&mut b), gauss(&mut b), gauss(&mut b)]
        );
    }
}
