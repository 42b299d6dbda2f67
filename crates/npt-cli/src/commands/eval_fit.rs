//! The fit rows of `npt eval`: the body model (`npt_body::model`) fitted to both meshes of a pair
//! and the identity re-skinned into the pose's fitted rotations (`npt_body::fit`, docs/FIT.md).

use anyhow::{Context, Result};
use npt_body::{fit_body, reskin, BenchmarkSet, BodyModel, FitOptions, Kit, PairMeshes, SetScores};

/// Shape components of the model the rows fit (docs/FIT.md: K by held-out reconstruction).
pub const COMPONENTS: usize = 20;

/// The model, and what its rows have scored.
pub struct FitRows {
    model: BodyModel,
    options: FitOptions,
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
        let model = BodyModel::build(kit, COMPONENTS).context("building the body model")?;
        Ok(Self {
            model,
            options: FitOptions::default(),
            template_order: SetScores::default(),
            residual: (0.0, 0),
            seconds: 0.0,
        })
    }

    /// One pair with the template's correspondence: both fits, then the identity re-skinned.
    pub fn score(&mut self, set: BenchmarkSet, m: &PairMeshes) -> Result<()> {
        let t = std::time::Instant::now();
        let order: Vec<u32> = (0..m.identity.positions.len() as u32).collect();
        let identity = fit_body(&self.model, &m.identity.positions, &order, &self.options)
            .context("fitting the body model to the identity")?;
        let pose = fit_body(&self.model, &m.pose.positions, &order, &self.options)
            .context("fitting the body model to the pose")?;
        let out = reskin(&self.model, &m.identity.positions, &order, &identity, &pose)
            .context("re-skinning the identity")?;
        self.seconds += t.elapsed().as_secs_f64();
        self.residual.0 += identity.rms + pose.rms;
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
