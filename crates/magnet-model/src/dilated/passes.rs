//! The convolution's element-wise passes: the ReLU of the forward's output and its mask on
//! the output gradient in the backward. Plain Rust loops, compiled twice: for the baseline
//! x86-64 (4-lane SSE2) and for AVX2 (8 lanes), the second chosen at run time where the CPU
//! has it. Both builds compute every element with the same operation, so they give the same
//! bits; only the speed differs (the passes read and write every activation of a training
//! step once more).

/// `y = max(y, 0)` (`f32::max`: a NaN becomes 0).
pub(crate) fn relu_in_place(y: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (just detected), the only requirement of the call.
        #[allow(unsafe_code)]
        unsafe {
            relu_avx2(y)
        };
        return;
    }
    relu_body(y);
}

/// `g = dy where y > 0, else 0` (the gradient through a ReLU whose output is `y`).
///
/// # Panics
/// If the three slices differ in length.
pub(crate) fn relu_mask(g: &mut [f32], y: &[f32], dy: &[f32]) {
    assert!(
        g.len() == y.len() && y.len() == dy.len(),
        "relu_mask: lengths"
    );
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (just detected), the only requirement of the call.
        #[allow(unsafe_code)]
        unsafe {
            mask_avx2(g, y, dy)
        };
        return;
    }
    mask_body(g, y, dy);
}

#[inline(always)]
fn relu_body(y: &mut [f32]) {
    for v in y.iter_mut() {
        *v = v.max(0.0);
    }
}

#[inline(always)]
fn mask_body(g: &mut [f32], y: &[f32], dy: &[f32]) {
    for ((gv, &yv), &dv) in g.iter_mut().zip(y).zip(dy) {
        *gv = if yv > 0.0 { dv } else { 0.0 };
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn relu_avx2(y: &mut [f32]) {
    relu_body(y);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn mask_avx2(g: &mut [f32], y: &[f32], dy: &[f32]) {
    mask_body(g, y, dy);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::uniform;

    /// Values with both zeros, NaN and infinities among them.
    fn awkward(n: usize, seed: u64) -> Vec<f32> {
        let mut v = uniform(n, seed);
        for (i, s) in [0.0, -0.0, f32::NAN, f32::INFINITY, f32::NEG_INFINITY]
            .iter()
            .enumerate()
        {
            v[i * 7 % n] = *s;
        }
        v
    }

    fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|f| f.to_bits()).collect()
    }

    #[test]
    fn both_builds_give_the_same_bits() {
        for n in [37, 200, 1000] {
            let y = awkward(n, 1);
            let dy = awkward(n, 2);
            let (mut r0, mut r1) = (y.clone(), y.clone());
            relu_body(&mut r0);
            relu_in_place(&mut r1);
            assert_eq!(bits(&r0), bits(&r1));
            assert!(r0.iter().all(|&v| v >= 0.0));
            let (mut g0, mut g1) = (vec![1.0; n], vec![1.0; n]);
            mask_body(&mut g0, &y, &dy);
            relu_mask(&mut g1, &y, &dy);
            assert_eq!(bits(&g0), bits(&g1));
            for i in 0..n {
                let want = if y[i] > 0.0 { dy[i] } else { 0.0 };
                assert_eq!(g0[i].to_bits(), want.to_bits());
            }
        }
    }
}
