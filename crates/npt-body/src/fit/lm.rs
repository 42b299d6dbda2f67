//! The Levenberg-Marquardt iterations of a fit (see the parent module for the model of a turn).

use faer::linalg::solvers::Solve;
use faer::{Mat, Side};
use glam::{DMat3, DQuat, DVec3};

use super::types::{pose_points, transforms, BodyFit, FitOptions, State};
use crate::model::BodyModel;
use crate::skinning::{Chain, IdentityRig};

/// Step of the forward-difference shape derivative (coefficients have unit variance).
const SHAPE_STEP: f64 = 1e-4;
/// A step is kept when it lowers the cost; the fit stops when it lowers it by less than this share.
const CONVERGED: f64 = 1e-7;

pub(super) struct Problem<'a> {
    model: &'a BodyModel,
    rows: Vec<u32>,
    targets: Vec<DVec3>,
    /// Per pair, the matrix its offset is measured through (`None`: plain distances): along the
    /// target's normal in full, across it at a fraction (a point may slide on the surface it
    /// was matched to, which is what a closest point on a different body's vertex lets it do).
    planes: Option<Vec<DMat3>>,
    options: &'a FitOptions,
    /// Fitted bones (the root first); the others keep their starting rotation.
    active: Vec<usize>,
    /// For each bone, the indices into `active` of itself and its fitted ancestors.
    ancestors: Vec<Vec<usize>>,
    /// The priors' weights in use (the options' ones, or scaled down for a second pass).
    shape_prior: f64,
    pose_prior: f64,
    learned_prior: f64,
}

/// The model at one state, on the sampled points.
struct Eval {
    skeleton: IdentityRig,
    chain: Chain,
    rest: Vec<DVec3>,
    pred: Vec<DVec3>,
    cost: f64,
}

impl<'a> Problem<'a> {
    pub fn new(
        model: &'a BodyModel,
        rows: Vec<u32>,
        targets: Vec<DVec3>,
        options: &'a FitOptions,
    ) -> Self {
        let j = model.bone_count();
        let mut mass = vec![0.0; j];
        for &r in &rows {
            for (b, w) in model.influences(r as usize) {
                mass[b] += w;
            }
        }
        // The root turns the whole body, whatever skin it carries itself.
        let active: Vec<usize> = (0..j)
            .filter(|&b| b == 0 || mass[b] >= options.active_mass)
            .collect();
        let mut slot = vec![None; j];
        for (a, &b) in active.iter().enumerate() {
            slot[b] = Some(a);
        }
        let ancestors = (0..j)
            .map(|b| {
                let mut list = Vec::new();
                let mut c = Some(b);
                while let Some(k) = c {
                    if let Some(a) = slot[k] {
                        list.push(a);
                    }
                    c = model.parents()[k];
                }
                list
            })
            .collect();
        Self {
            model,
            rows,
            targets,
            planes: None,
            options,
            active,
            ancestors,
            shape_prior: options.shape_prior,
            pose_prior: options.pose_prior,
            learned_prior: options.learned_pose_prior,
        }
    }

    /// Measures each pair's offset mostly along `normals[i]` (the target's surface normal), with
    /// `tangent` (0..1) of the offset across it.
    pub fn with_planes(mut self, normals: &[DVec3], tangent: f64) -> Self {
        let t = tangent.clamp(0.0, 1.0).sqrt();
        self.planes = Some(
            normals
                .iter()
                .map(|n| {
                    let nn = DMat3::from_cols(*n * n.x, *n * n.y, *n * n.z);
                    nn + (DMat3::IDENTITY - nn) * t
                })
                .collect(),
        );
        self
    }

    /// The offset of pair `i` as the cost measures it.
    fn offset(&self, i: usize, d: DVec3) -> DVec3 {
        match &self.planes {
            Some(p) => p[i] * d,
            None => d,
        }
    }

    /// Scales every prior's weight (relative to the options').
    pub fn scale_priors(&mut self, scale: f64) {
        self.shape_prior = self.options.shape_prior * scale;
        self.pose_prior = self.options.pose_prior * scale;
        self.learned_prior = self.options.learned_pose_prior * scale;
    }

    fn parameter_count(&self) -> usize {
        3 + 3 * self.active.len() + self.model.shape_count()
    }

    fn predict(&self, state: &State) -> (IdentityRig, Vec<DVec3>, Vec<DVec3>) {
        let skeleton = self.model.skeleton(&state.beta);
        let rest = self.model.rest_points(&state.beta, &self.rows);
        let pred = pose_points(self.model, &skeleton, state, &rest, &self.rows);
        (skeleton, rest, pred)
    }

    fn evaluate(&self, state: &State) -> Eval {
        let (skeleton, rest, pred) = self.predict(state);
        let chain = self.model.chain(&skeleton, &state.rotations, state.root);
        let cost = self.cost(state, &pred);
        Eval {
            skeleton,
            chain,
            rest,
            pred,
            cost,
        }
    }

    /// Huber loss of the distances plus the priors.
    fn cost(&self, state: &State, pred: &[DVec3]) -> f64 {
        let h = self.options.huber;
        let data: f64 = pred
            .iter()
            .zip(&self.targets)
            .enumerate()
            .map(|(i, (p, t))| {
                let d = self.offset(i, *p - *t).length();
                if d < h {
                    0.5 * d * d
                } else {
                    h * (d - 0.5 * h)
                }
            })
            .sum();
        let shape: f64 = state.beta.iter().map(|b| b * b).sum();
        let pose: f64 = state.rotations[1..]
            .iter()
            .map(|r| log_rotation(*r).length_squared())
            .sum();
        let learned = if self.learned_prior > 0.0 {
            let prior = self.model.pose_prior();
            (1..state.rotations.len())
                .map(|c| {
                    let d = log_rotation(state.rotations[c]) - prior.mean[c];
                    (d * d).dot(prior.precision[c])
                })
                .sum()
        } else {
            0.0
        };
        data + 0.5 * self.shape_prior * shape
            + 0.5 * self.pose_prior * pose
            + 0.5 * self.learned_prior * learned
    }

    /// J^T W J and J^T W r (W: Huber's weights), with the priors added. A point moves only with
    /// the root, its bones' fitted ancestors and the shape, so each point's few columns are
    /// accumulated on their own (the dense Jacobian's product cost ~6x more on the kit's bones).
    fn normal_equations(&self, state: &State, e: &Eval) -> (Mat<f64>, Mat<f64>) {
        let n = self.rows.len();
        let p = self.parameter_count();
        let shape0 = 3 + 3 * self.active.len();
        let mut h = Mat::<f64>::zeros(p, p);
        let mut g = Mat::<f64>::zeros(p, 1);
        let tf = transforms(&e.skeleton, &e.chain);
        let shape_preds = self.shape_predictions(state);
        // Per point: (active slot, sum of W_ib y_ib, sum of W_ib) over the bones under that slot.
        let mut sums: Vec<(usize, DVec3, f64)> = Vec::new();
        // The point's nonzero columns: index and the column's three entries.
        let mut cols: Vec<(usize, DVec3)> = Vec::new();
        for i in 0..n {
            let d = self.offset(i, e.pred[i] - self.targets[i]);
            let dist = d.length();
            let sw = if dist < self.options.huber {
                1.0
            } else {
                (self.options.huber / dist).sqrt()
            };
            let r = d * sw;
            cols.clear();
            for a in 0..3 {
                let mut unit = DVec3::ZERO;
                unit[a] = sw;
                cols.push((a, unit));
            }
            sums.clear();
            for (b, w) in self.model.influences(self.rows[i] as usize) {
                let y = tf[b].0 * e.rest[i] + tf[b].1;
                for &slot in &self.ancestors[b] {
                    match sums.iter_mut().find(|s| s.0 == slot) {
                        Some(s) => {
                            s.1 += y * w;
                            s.2 += w;
                        }
                        None => sums.push((slot, y * w, w)),
                    }
                }
            }
            for &(slot, wy, wsum) in &sums {
                let s = (wy - e.chain.w[self.active[slot]] * wsum) * sw;
                // d(point)/d(turn) = -[S]x, column by column.
                let col = 3 + 3 * slot;
                cols.push((col, DVec3::new(0.0, -s.z, s.y)));
                cols.push((col + 1, DVec3::new(s.z, 0.0, -s.x)));
                cols.push((col + 2, DVec3::new(-s.y, s.x, 0.0)));
            }
            for (k, pk) in shape_preds.iter().enumerate() {
                cols.push((shape0 + k, (pk[i] - e.pred[i]) / SHAPE_STEP * sw));
            }
            if let Some(planes) = &self.planes {
                for c in &mut cols {
                    c.1 = planes[i] * c.1;
                }
            }
            for (a, &(ca, va)) in cols.iter().enumerate() {
                g[(ca, 0)] += va.dot(r);
                for &(cb, vb) in &cols[a..] {
                    let v = va.dot(vb);
                    h[(ca, cb)] += v;
                    if ca != cb {
                        h[(cb, ca)] += v;
                    }
                }
            }
        }
        for (k, b) in state.beta.iter().enumerate() {
            h[(shape0 + k, shape0 + k)] += self.shape_prior;
            g[(shape0 + k, 0)] += self.shape_prior * b;
        }
        for (slot, &c) in self.active.iter().enumerate().skip(1) {
            // d/dw of 0.5 |log D_c|^2 is G_c log D_c (the rotation's axis is its own fixed point).
            let grad = e.chain.g[c] * log_rotation(state.rotations[c]) * self.pose_prior;
            for a in 0..3 {
                h[(3 + 3 * slot + a, 3 + 3 * slot + a)] += self.pose_prior;
                g[(3 + 3 * slot + a, 0)] += grad[a];
            }
            if self.learned_prior > 0.0 {
                self.add_learned_prior(&mut h, &mut g, slot, e.chain.g[c], state.rotations[c], c);
            }
        }
        (h, g)
    }

    /// The learned prior's gradient and Gauss-Newton block for a bone's world turn, taking
    /// d(log D_c)/dw as G_c^T (exact at D_c = I; the cost itself is exact, so steps stay honest).
    fn add_learned_prior(
        &self,
        h: &mut Mat<f64>,
        g: &mut Mat<f64>,
        slot: usize,
        world: DMat3,
        rotation: DMat3,
        bone: usize,
    ) {
        let prior = self.model.pose_prior();
        let p = prior.precision[bone] * self.learned_prior;
        let d = log_rotation(rotation) - prior.mean[bone];
        let grad = world * (p * d);
        let block = world * DMat3::from_diagonal(p) * world.transpose();
        let o = 3 + 3 * slot;
        for r in 0..3 {
            g[(o + r, 0)] += grad[r];
            for c in 0..3 {
                h[(o + r, o + c)] += block.col(c)[r];
            }
        }
    }

    /// The sampled points' positions with each shape coefficient moved by `SHAPE_STEP`.
    fn shape_predictions(&self, state: &State) -> Vec<Vec<DVec3>> {
        (0..self.model.shape_count())
            .map(|k| {
                let mut moved = state.clone();
                moved.beta[k] += SHAPE_STEP;
                self.predict(&moved).2
            })
            .collect()
    }

    /// The state moved by `step` (translation, world-axis turns about the joints, shape).
    fn apply(&self, state: &State, chain: &Chain, step: &Mat<f64>) -> State {
        let mut next = state.clone();
        next.root += DVec3::new(step[(0, 0)], step[(1, 0)], step[(2, 0)]);
        for (slot, &c) in self.active.iter().enumerate() {
            let o = 3 + 3 * slot;
            let w = DVec3::new(step[(o, 0)], step[(o + 1, 0)], step[(o + 2, 0)]);
            // G_c <- exp(w) G_c, i.e. D_c <- D_c exp(G_c^T w).
            let local = DMat3::from_quat(DQuat::from_scaled_axis(chain.g[c].transpose() * w));
            next.rotations[c] = state.rotations[c] * local;
        }
        let shape0 = 3 + 3 * self.active.len();
        for (k, b) in next.beta.iter_mut().enumerate() {
            *b += step[(shape0 + k, 0)];
        }
        next
    }

    /// Solves (H + lambda diag H) x = -g; `None` when the damped matrix is not positive definite.
    fn damped_step(h: &Mat<f64>, g: &Mat<f64>, lambda: f64) -> Option<Mat<f64>> {
        let mut m = h.clone();
        for k in 0..m.nrows() {
            m[(k, k)] += lambda * (h[(k, k)] + 1e-9);
        }
        let llt = m.llt(Side::Lower).ok()?;
        let x = llt.solve(g);
        let finite = (0..x.nrows()).all(|k| x[(k, 0)].is_finite());
        finite.then(|| -x)
    }

    pub fn solve(&self, start: State) -> BodyFit {
        let mut state = start;
        let mut eval = self.evaluate(&state);
        let mut lambda = 1e-3;
        let mut iterations = 0;
        'outer: while iterations < self.options.iterations {
            iterations += 1;
            let (h, g) = self.normal_equations(&state, &eval);
            loop {
                if let Some(step) = Self::damped_step(&h, &g, lambda) {
                    let next = self.apply(&state, &eval.chain, &step);
                    let next_eval = self.evaluate(&next);
                    if next_eval.cost < eval.cost {
                        let gain = (eval.cost - next_eval.cost) / eval.cost.max(1e-300);
                        state = next;
                        eval = next_eval;
                        lambda = (lambda / 3.0).max(1e-9);
                        if gain < CONVERGED {
                            break 'outer;
                        }
                        break;
                    }
                }
                lambda *= 4.0;
                if lambda > 1e6 {
                    break 'outer;
                }
            }
        }
        let rms = (eval
            .pred
            .iter()
            .zip(&self.targets)
            .map(|(p, t)| p.distance_squared(*t))
            .sum::<f64>()
            / self.targets.len().max(1) as f64)
            .sqrt();
        BodyFit {
            shape: state.beta,
            rotations: state.rotations,
            root: state.root,
            rms,
            iterations,
        }
    }
}

/// The axis-angle vector of a rotation, with the angle in [0, pi].
pub(crate) fn log_rotation(m: DMat3) -> DVec3 {
    let q = DQuat::from_mat3(&m).normalize();
    let q = if q.w < 0.0 { -q } else { q };
    q.to_scaled_axis()
}
