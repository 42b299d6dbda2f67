//! The fit rows of `npt eval`: the fit route of `npt transfer` (`npt_runtime::fit_route`: the body
//! model fitted to both meshes of a pair, the identity re-skinned into the pose's fitted rotations;
//! docs/FIT.md), placed as the benchmark places meshes.

use anyhow::{Context, Result};
use npt_body::{BenchmarkSet, BodyModel, Kit, PairMeshes, SetScores};
use npt_core::transfer::TransferOptions;
use npt_runtime::fit_route::{body_model, FitTransfer};
use std::sync::Arc;

/// The model, and what its rows have scored.
pub struct FitRows {
    model: Arc<BodyModel>,
    /// Both meshes in the kit's vertex order (the template's: the correspondence is exact).
    pub template_order: SetScores,
    /// Sum of the fits' RMS residuals (metres) and the number of fits.
    pub residual: (f64, usize),
    /// Seconds in fitting and re-skinning, summed over pairs.
    pub seconds: f64,
}

impl FitRows {
    /// The model built from the kit's training identities (never its `test` ones).
    pub fn new(kit: &Kit) -> Result<Self> {
        let model = body_model(kit).context("building the body model")?;
        Ok(Self {
            model: Arc::new(model),
            template_order: SetScores::default(),
            residual: (0.0, 0),
            seconds: 0.0,
        })
    }

    /// One pair with the template's correspondence: both fits, then the identity re-skinned.
    pub fn score(&mut self, set: BenchmarkSet, m: &PairMeshes) -> Result<()> {
        let t = std::time::Instant::now();
        let opts = TransferOptions::reference();
        let fitted = FitTransfer::new(self.model.clone(), &m.identity.positions, &opts)
            .context("fitting the body model to the identity")?;
        let (out, pose_rms) = fitted
            .transfer(&m.pose.positions, &opts)
            .context("fitting the body model to the pose")?;
        self.seconds += t.elapsed().as_secs_f64();
        self.residual.0 += fitted.identity_residual() + pose_rms;
        self.residual.1 += 2;
        let row = self.template_order.at(set);
        row.add(&out, &m.ground_truth.positions)?;
        row.add_edge(&m.identity.triangles, &out, &m.identity.positions);
        Ok(())
    }

    /// Pairs the template-order row scored.
    pub fn template_order_pairs(&self) -> usize {
        BenchmarkSet::ALL
            .iter()
            .filter_map(|&s| self.template_order.get(s).map(npt_body::Score::scored))
            .sum()
    }

    /// Mean RMS residual of the fits, millimetres.
    pub fn residual_mm(&self) -> Option<f64> {
        (self.residual.1 > 0).then(|| self.residual.0 / self.residual.1 as f64 * 1e3)
    }
}
