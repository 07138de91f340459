//! The genealogy smoother: the final weights carried back along each particle's ancestry give
//! the smoothed mean at every step, which is then interpolated between steps per sample.
use crate::positioning::pdr::Step;

/// The particle positions after every step (as `f32`, to halve the memory) and, for the
/// steps that resampled, each particle's ancestor.
pub(super) struct Genealogy {
    x: Vec<Vec<f32>>,
    y: Vec<Vec<f32>>,
    ancestors: Vec<Option<Vec<u32>>>,
}

impl Genealogy {
    /// An empty history with room for `steps` steps.
    pub(super) fn with_capacity(steps: usize) -> Self {
        Genealogy {
            x: Vec::with_capacity(steps),
            y: Vec::with_capacity(steps),
            ancestors: Vec::with_capacity(steps),
        }
    }

    /// Records the positions after a step; `ancestors[i]` is the particle (before this step's
    /// resampling) that particle `i` descends from, `None` when the step did not resample.
    pub(super) fn record(&mut self, x: &[f64], y: &[f64], ancestors: Option<Vec<u32>>) {
        self.x.push(x.iter().map(|&v| v as f32).collect());
        self.y.push(y.iter().map(|&v| v as f32).collect());
        self.ancestors.push(ancestors);
    }

    /// The smoothed mean at every recorded step: the final weights `w` applied to each
    /// final particle's ancestor at that step.
    pub(super) fn smooth(&self, w: &[f64]) -> Vec<[f64; 2]> {
        let k_steps = self.x.len();
        let mut cur: Vec<u32> = (0..w.len() as u32).collect();
        let mut smoothed = vec![[0.0; 2]; k_steps];
        for k in (0..k_steps).rev() {
            let (mut sx, mut sy) = (0.0, 0.0);
            for (i, &c) in cur.iter().enumerate() {
                sx += w[i] * f64::from(self.x[k][c as usize]);
                sy += w[i] * f64::from(self.y[k][c as usize]);
            }
            smoothed[k] = [sx, sy];
            if let Some(a) = &self.ancestors[k] {
                for c in cur.iter_mut() {
                    *c = a[*c as usize];
                }
            }
        }
        smoothed
    }
}

/// Per-sample smoothed estimate: the first step's value up to it, the last step's from it
/// on, linear in between; `init` everywhere without steps.
pub(super) fn interpolate_steps(
    steps: &[Step],
    step_m: &[[f64; 2]],
    init: [f64; 2],
    n_samples: usize,
) -> Vec<[f64; 2]> {
    let (Some(first), Some(last)) = (steps.first(), steps.last()) else {
        return vec![init; n_samples];
    };
    let mut k = 0usize;
    (0..n_samples)
        .map(|i| {
            while k + 1 < steps.len() && steps[k + 1].index <= i {
                k += 1;
            }
            if i <= first.index {
                step_m[0]
            } else if i >= last.index {
                step_m[steps.len() - 1]
            } else {
                let (a, b) = (steps[k].index, steps[k + 1].index);
                let u = (i - a) as f64 / (b - a).max(1) as f64;
                let (pa, pb) = (step_m[k], step_m[k + 1]);
                [pa[0] + u * (pb[0] - pa[0]), pa[1] + u * (pb[1] - pa[1])]
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(index: usize) -> Step {
        Step {
            index,
            t_s: index as f64,
            start_index: index.saturating_sub(1),
            length_m: 1.0,
            heading_rad: 0.0,
            dheading_rad: 0.0,
        }
    }

    #[test]
    fn smoother_follows_the_ancestry_of_the_final_particles() {
        // Two particles; at step 1 both descend from particle 0, so the final weights say
        // nothing about particle 1's past: step 0's smoothed mean is particle 0's position.
        let mut g = Genealogy::with_capacity(2);
        g.record(&[0.0, 10.0], &[0.0, 0.0], None);
        g.record(&[1.0, 3.0], &[2.0, 2.0], Some(vec![0, 0]));
        let s = g.smooth(&[0.5, 0.5]);
        assert_eq!(s, vec![[0.0, 0.0], [2.0, 2.0]]);
        // Without resampling the smoothed mean is the final weights on each step's cloud.
        let mut g = Genealogy::with_capacity(2);
        g.record(&[0.0, 10.0], &[0.0, 0.0], None);
        g.record(&[1.0, 3.0], &[2.0, 2.0], None);
        assert_eq!(g.smooth(&[0.75, 0.25]), vec![[2.5, 0.0], [1.5, 2.0]]);
    }

    #[test]
    fn interpolation_holds_the_ends_and_is_linear_between_steps() {
        let steps = [step(2), step(6)];
        let m = [[0.0, 0.0], [4.0, 8.0]];
        let s = interpolate_steps(&steps, &m, [9.0, 9.0], 8);
        assert_eq!(s[0], [0.0, 0.0]);
        assert_eq!(s[2], [0.0, 0.0]);
        assert_eq!(s[3], [1.0, 2.0]);
        assert_eq!(s[5], [3.0, 6.0]);
        assert_eq!(s[7], [4.0, 8.0]);
        assert_eq!(
            interpolate_steps(&[], &[], [9.0, 9.0], 3),
            vec![[9.0, 9.0]; 3]
        );
    }
}
