//! The fit rows of `npt eval`: the fit route of `npt transfer` (`npt_runtime::fit_route`: the body
//! model fitted to both meshes of a pair, the identity re-skinned into the pose's fitted rotations;
//! docs/FIT.md), placed as the benchmark places meshes: once in the kit's vertex order (the
//! template's, exact), once with both orders shuffled (the fit then starts from the
//! correspondence network's canonical coordinates, as for any mesh from outside the kit).

use anyhow::{anyhow, Context, Result};
use glam::Vec3;
use npt_body::{BenchmarkSet, BodyModel, Kit, PairMeshes, SetScores};
use npt_core::corr::CorrBackend;
use npt_core::transfer::{Placement, TransferOptions};
use npt_geom::facing::FacingChoice;
use npt_geom::perturb::{permute_points, permute_triangles, unpermute_points};
use npt_mesh::random::SplitMix64;
use npt_runtime::facing::network_facings;
use npt_runtime::fit_route::{body_model, FitStart, FitTransfer, TRUSTED_RESIDUAL};
use std::sync::Arc;

/// The model, and what its rows have scored.
pub struct FitRows {
    model: Arc<BodyModel>,
    /// Both meshes in the kit's vertex order (the template's: the correspondence is exact).
    pub template_order: SetScores,
    /// Both meshes shuffled: the fit from canonical coordinates.
    pub shuffled: SetScores,
    /// What the pipeline writes for the shuffled pairs: the fit, or `fallback` (the refined
    /// network) where a fit stayed over [`TRUSTED_RESIDUAL`].
    pub default: SetScores,
    /// Shuffled pairs whose fit (either side) stayed over [`TRUSTED_RESIDUAL`] (the pipeline
    /// would take another route for them), and the sum of their residuals and count.
    pub untrusted: usize,
    pub shuffled_residual: (f64, usize),
    pub shuffled_seconds: f64,
    /// Per shuffled pair: manifest index, set, PMD x1e-4, both fits' residuals (mm), facings, times.
    pub per_pair: Vec<serde_json::Value>,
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
            shuffled: SetScores::default(),
            default: SetScores::default(),
            untrusted: 0,
            shuffled_residual: (0.0, 0),
            shuffled_seconds: 0.0,
            per_pair: Vec::new(),
        })
    }

    /// One pair with the template's correspondence: both fits, then the identity re-skinned.
    pub fn score(&mut self, set: BenchmarkSet, m: &PairMeshes) -> Result<()> {
        let t = std::time::Instant::now();
        let opts = TransferOptions::reference();
        let fitted = FitTransfer::new(
            self.model.clone(),
            &m.identity.positions,
            &m.identity.triangles,
            FitStart::TemplateOrder,
            &opts,
        )
        .context("fitting the body model to the identity")?;
        let (out, pose_fit) = fitted
            .transfer(
                &m.pose.positions,
                &m.pose.triangles,
                FitStart::TemplateOrder,
                None,
                &opts,
            )
            .context("fitting the body model to the pose")?;
        let pose_rms = pose_fit.fit.rms;
        self.seconds += t.elapsed().as_secs_f64();
        self.residual.0 += fitted.identity_residual() + pose_rms;
        self.residual.1 += 2;
        let row = self.template_order.at(set);
        row.add(&out, &m.ground_truth.positions)?;
        row.add_edge(&m.identity.triangles, &out, &m.identity.positions);
        Ok(())
    }

    /// One pair with both vertex orders shuffled (seeded by the pair's manifest `index`): facings
    /// by the network's search and canonical coordinates from the correspondence network, as
    /// the pipeline's fit route takes meshes that are not bodies of the template. `fallback` is
    /// the route the pipeline takes where a fit stays far (the refined network's result, in the
    /// identity's order).
    pub fn score_shuffled(
        &mut self,
        set: BenchmarkSet,
        index: usize,
        m: &PairMeshes,
        be: &mut dyn npt_core::Backend,
        corr: &mut dyn CorrBackend,
        fallback: &[Vec3],
    ) -> Result<()> {
        let mut rng = SplitMix64::new(0xf17_0000 + index as u64);
        let id_perm = rng.permutation(m.identity.positions.len());
        let pose_perm = rng.permutation(m.pose.positions.len());
        let identity = permute_points(&m.identity.positions, &id_perm);
        let id_tris = permute_triangles(&m.identity.triangles, &id_perm);
        let pose = permute_points(&m.pose.positions, &pose_perm);
        let pose_tris = permute_triangles(&m.pose.triangles, &pose_perm);
        let base = TransferOptions::reference();
        let facings = network_facings(
            be,
            &identity,
            &id_tris,
            FacingChoice::Auto,
            &pose,
            &pose_tris,
            FacingChoice::Auto,
            &base,
        )?;
        let opts = facings.apply(&base);
        let t = std::time::Instant::now();
        let canonical =
            |corr: &mut dyn CorrBackend, pts: &[Vec3], up, facing| -> Result<Vec<Vec3>> {
                let placed = Placement::new(pts, up, opts.scale)
                    .facing(facing)
                    .to_network(pts);
                corr.canonical(&[&placed])?
                    .into_iter()
                    .next()
                    .ok_or_else(|| anyhow!("the correspondence network gave nothing"))
            };
        let id_c = canonical(corr, &identity, opts.identity_up, opts.identity_facing)?;
        let pose_c = canonical(corr, &pose, opts.pose_up, opts.pose_facing)?;
        let canonical_s = t.elapsed().as_secs_f64();
        let fitted = FitTransfer::new(
            self.model.clone(),
            &identity,
            &id_tris,
            FitStart::Canonical(&id_c),
            &opts,
        )
        .context("fitting the body model to the shuffled identity")?;
        let (out, pose_fit) = fitted
            .transfer(&pose, &pose_tris, FitStart::Canonical(&pose_c), None, &opts)
            .context("fitting the body model to the shuffled pose")?;
        self.shuffled_seconds += t.elapsed().as_secs_f64();
        let worst = fitted.identity_residual().max(pose_fit.fit.rms);
        let trusted = worst <= TRUSTED_RESIDUAL;
        if !trusted {
            self.untrusted += 1;
        }
        self.shuffled_residual.0 += fitted.identity_residual() + pose_fit.fit.rms;
        self.shuffled_residual.1 += 2;
        let out = unpermute_points(&out, &id_perm);
        let pmd = npt_geom::metrics::pmd(&out, &m.ground_truth.positions);
        self.per_pair.push(serde_json::json!({
            "pair": index, "set": set.as_str(), "pmd_e4": pmd.map(|p| p * 1e4),
            "identity_residual_mm": fitted.identity_residual() * 1e3,
            "pose_residual_mm": pose_fit.fit.rms * 1e3,
            "canonical_s": canonical_s, "seconds": t.elapsed().as_secs_f64(),
            "identity_facing": opts.identity_facing.name(), "pose_facing": opts.pose_facing.name(),
        }));
        let row = self.shuffled.at(set);
        row.add(&out, &m.ground_truth.positions)?;
        row.add_edge(&m.identity.triangles, &out, &m.identity.positions);
        let written = if trusted { &out[..] } else { fallback };
        let row = self.default.at(set);
        row.add(written, &m.ground_truth.positions)?;
        row.add_edge(&m.identity.triangles, written, &m.identity.positions);
        Ok(())
    }

    /// Pairs the template-order row scored.
    pub fn template_order_pairs(&self) -> usize {
        BenchmarkSet::ALL
            .iter()
            .filter_map(|&s| self.template_order.get(s).map(npt_body::Score::scored))
            .sum()
    }

    /// Pairs the shuffled row scored.
    pub fn shuffled_pairs(&self) -> usize {
        BenchmarkSet::ALL
            .iter()
            .filter_map(|&s| self.shuffled.get(s).map(npt_body::Score::scored))
            .sum()
    }

    /// Mean RMS residual of the shuffled row's fits, millimetres.
    pub fn shuffled_residual_mm(&self) -> Option<f64> {
        (self.shuffled_residual.1 > 0)
            .then(|| self.shuffled_residual.0 / self.shuffled_residual.1 as f64 * 1e3)
    }

    /// Mean RMS residual of the fits, millimetres.
    pub fn residual_mm(&self) -> Option<f64> {
        (self.residual.1 > 0).then(|| self.residual.0 / self.residual.1 as f64 * 1e3)
    }
}
