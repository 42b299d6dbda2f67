//! `npt eval`: the seen / unseen / wide-unseen benchmark on the Anny body kit, PMD as the reference.

use crate::backend::{self, BackendArgs};
use anyhow::{bail, Context, Result};
use glam::Vec3;
use indicatif::{ProgressBar, ProgressStyle};
use npt_body::{BenchmarkPair, BenchmarkSet, Kit, PairMeshes, Score, SetScores};
use npt_core::correspondence::pose_in_identity_frame;
use npt_core::transfer::{transfer_with, TransferOptions};
use npt_deform::learned::LearnedTransfer;
use npt_deform::refine::{Refiner, DEFAULT_SMOOTHING};
use npt_deform::rotation::{RotationOptions, RotationTransfer};
use npt_geom::facing::{Facing, FacingChoice};
use npt_geom::perturb::{
    add_noise, normal_field, permute_points, permute_triangles, unpermute_points,
};
use npt_mesh::density::{plane_subset, subdivide};
use npt_mesh::random::SplitMix64;
use npt_mesh::save_mesh;
use npt_runtime::facing::{network_facings, order_facings, Facings};
use serde_json::json;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Evaluate a model on the benchmark pairs of the body kit.
///
/// Every pair is posed in Rust from the kit, the identity's and the pose's vertex orders are shuffled
/// independently (as the paper does), each row finds both meshes' facings with the search
/// `npt transfer` runs by default (`--facing auto` on both sides: the same functions,
/// `npt_runtime::facing`), the model runs, its output is un-shuffled and compared with the
/// ground truth: PMD = mean((pred - gt)^2) over the V x 3 array after centring both on their
/// bounding-box centres, reported x 1e-4, with the mean vertex distance in millimetres beside it.
/// Reference rows on the same pairs: "no-op" (output = identity mesh) and "pose copy" (output = pose
/// mesh, possible because the kit shares one topology). The `shared_topology` row is what
/// `npt transfer` does when both meshes are bodies of one template: the pairs in their true vertex
/// order, rotation transfer of the identity's surface onto the pose mesh (`npt_deform::rotation`);
/// every other row keeps the shuffled orders, so no other path can take that shortcut
/// (`shared_topology_fixed_facing`, for diagnosis, is the same with both facings fixed at +z, the
/// kit's). `fit_template_order` fits the body model (`npt_body::model`, built from the kit's
/// training identities) to both meshes in the kit's vertex order and re-skins the identity into the
/// pose's fitted rotations (docs/FIT.md). Each row counts the pairs whose facings came out other than +z (`turned`: every kit
/// body faces +z, so each is a wrong result) and those reported doubtful. The
/// `learned` rows are what `npt transfer` does for meshes that share nothing: the correspondence
/// network's canonical coordinates of both meshes (the pose shuffled), matched by nearest
/// neighbours (then `--corr-rounds` of re-matching in position + canonical space), then rotation
/// transfer; `learned_network_guess` re-matches from the tools' network result instead.
/// `selected` is `--correspondence best`: per pair, the refined network result unless a learned
/// one (plain or from the network's guess) lies clearly closer to the pose mesh's surface (no
/// ground truth); `best_candidate` the one of lowest PMD (reads the ground truth: a bound on
/// any such choice, not a tool).
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Examples:\n  npt eval --json\n  npt eval --weights my.safetensors --noise 0.01\n  npt eval --limit 8   # quick look: 8 pairs per set"
)]
pub struct Args {
    #[command(flatten)]
    pub model: crate::weights::ModelArgs,
    /// Body kit (safetensors) holding the benchmark manifest; default: found as `npt kit` finds it.
    #[arg(long)]
    pub kit: Option<PathBuf>,
    /// Gaussian noise on the pose mesh, as a fraction of its bounding-box diagonal (paper Fig. 12).
    #[arg(long, default_value_t = 0.0)]
    pub noise: f64,
    /// Use only the first N pairs of each set.
    #[arg(long)]
    pub limit: Option<usize>,
    /// Add a baseline row: `dt` = Deformation Transfer (Sumner & Popovic 2004), which also gets the
    /// "third mesh" (the pose mesh's identity in the identity mesh's pose) and the shared topology.
    #[arg(long, value_parser = ["dt"])]
    pub baseline: Option<String>,
    /// Skip the density rows (identity or pose mesh denser on one side of a random plane than on
    /// the other, by 4:1; pose mesh subdivided), which triple the run's network passes.
    #[arg(long)]
    pub no_density: bool,
    /// Skip the refined row (the network's result refined onto the identity's surface, what
    /// `npt transfer` writes by default; `npt_deform::refine`).
    #[arg(long)]
    pub no_refine: bool,
    /// Correspondence network for the learned rows (safetensors); default: the shipped one.
    #[arg(long, env = "NPT_CORR_WEIGHTS")]
    pub corr_weights: Option<PathBuf>,
    /// Skip the learned-correspondence rows.
    #[arg(long)]
    pub no_learned: bool,
    /// Skip the fit rows (the body model fitted to both meshes, the identity re-skinned into the
    /// pose's fitted rotations; docs/FIT.md).
    #[arg(long)]
    pub no_fit: bool,
    /// Skip the stylized rows: every pair again with its identity stylized through the kit's
    /// skeleton (head x0.8-1.8, limb lengths and girths x0.7-1.4, torso girth x0.8-1.3, seeded by
    /// the pair; `npt_body::stylize`), the ground truth the stylized body in the pose; every row
    /// as above, under `stylized` in the JSON. Doubles the run.
    #[arg(long)]
    pub no_stylized: bool,
    /// Canonical distance (metres) up to which a learned match counts as sure (confidence 1,
    /// falling to 0 at three times it).
    #[arg(long, default_value_t = npt_deform::learned::DEFAULT_SURE)]
    pub corr_sure: f32,
    /// Rotation neighbourhood (rings) of the learned rows' rotation transfer.
    #[arg(long, default_value_t = npt_deform::learned::rotation_options().rings)]
    pub corr_rings: usize,
    /// Smoothing length of the learned rows' rotation transfer (fraction of sqrt(area)).
    #[arg(long, default_value_t = npt_deform::learned::rotation_options().smoothing)]
    pub corr_smoothing: f64,
    /// Rounds of joint (position + canonical) re-matching after the first learned transfer.
    #[arg(long, default_value_t = npt_deform::learned::DEFAULT_ROUNDS)]
    pub corr_rounds: usize,
    /// Rounds of re-weighting the learned matches by their transfer residuals
    /// (`npt_deform::learned::LearnedTransfer::reweight`).
    #[arg(long, default_value_t = npt_deform::learned::DEFAULT_ROBUST_ROUNDS)]
    pub corr_robust: usize,
    /// Residual (a multiple of the median) at which re-weighting halves a match's confidence.
    #[arg(long, default_value_t = npt_deform::learned::DEFAULT_ROBUST_SCALE)]
    pub corr_robust_scale: f32,
    /// Weight of the canonical coordinate against position in joint re-matching.
    #[arg(long, default_value_t = npt_deform::learned::DEFAULT_JOINT_WEIGHT)]
    pub corr_weight: f32,
    /// Write one JSON line per pair into this file: its set and index, and each candidate of the
    /// `selected` row (refined, learned, learned_network_guess) with its PMD, surface fit and
    /// edge distortion (for studying choice rules).
    #[arg(long, value_name = "FILE")]
    pub per_pair: Option<PathBuf>,
    /// Use the ground truth as the prediction (sanity check: must give exactly 0).
    #[arg(long)]
    pub oracle: bool,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Write pose / identity / result (refined unless `--no-refine`) / ground-truth OBJs of the first `--dump-count` pairs of each
    /// set into this folder (for pictures).
    #[arg(long)]
    pub dump: Option<PathBuf>,
    #[arg(long, default_value_t = 2)]
    pub dump_count: usize,
    #[command(flatten)]
    pub backend: BackendArgs,
}

/// Every row of the report: the model, the references, and the density and baseline rows.
#[derive(Default)]
struct Rows {
    model: SetScores,
    /// The model's result refined onto the identity's surface (the tools' default output).
    refined: SetScores,
    /// Rotation transfer with vertex order as the correspondence (the tools' output for meshes
    /// of one template).
    shared_topology: SetScores,
    /// The same with both facings fixed at the kit's (+z): a diagnosis row, not a tool's output.
    shared_fixed_facing: SetScores,
    /// Per row, pairs whose facings came out other than +z (every kit body faces +z).
    turned: BTreeMap<&'static str, usize>,
    /// Per row, pairs whose facing the search reported doubtful.
    doubtful: BTreeMap<&'static str, usize>,
    /// Each turned result: its row, pair (manifest index) and facings.
    turned_pairs: Vec<serde_json::Value>,
    /// The manifest index of the pair being scored.
    pair: usize,
    /// Rotation transfer through the correspondence network's matches.
    learned: SetScores,
    /// The same, re-matched in position + canonical space from the network's result.
    learned_network_guess: SetScores,
    /// Per pair, what `--correspondence best` takes of the network's refined result and the two
    /// learned results ([`npt_runtime::pipeline::choose_by_fit`] of their surface fits).
    selected: SetScores,
    /// How often `selected` took each candidate (refined, learned, learned_network_guess).
    selected_counts: [usize; 3],
    /// Per pair, whichever of those three has the lowest PMD: a bound on any choice among them
    /// (it reads the ground truth, so no tool can do it).
    best_candidate: SetScores,
    /// `--per-pair` lines, in pair order.
    per_pair: Vec<serde_json::Value>,
    /// Share of identity vertices matched with full confidence, summed over pairs, and the pairs.
    learned_sure: (f64, usize),
    noop: SetScores,
    copy: SetScores,
    /// Only the edge distortion of the ground truth: what a perfect result scores on that figure.
    truth: SetScores,
    density_identity: SetScores,
    density_pose: SetScores,
    subdivided_pose: SetScores,
    dt: SetScores,
    /// Deformation Transfer's factorization and transfer seconds, summed.
    dt_seconds: (f64, f64),
}

/// One transfer as the paper evaluates it: both meshes in independent random vertex orders, the
/// output put back into the identity's order; the facings found as `npt transfer` finds them on
/// this route (the network's).
fn predict(
    be: &mut dyn npt_core::Backend,
    (identity, id_tris): (&[Vec3], &[[u32; 3]]),
    (pose, pose_tris): (&[Vec3], &[[u32; 3]]),
    rng: &mut SplitMix64,
) -> Result<(Vec<Vec3>, Facings)> {
    let id_perm = rng.permutation(identity.len());
    let pose_perm = rng.permutation(pose.len());
    let id_s = permute_points(identity, &id_perm);
    let pose_s = permute_points(pose, &pose_perm);
    let base = TransferOptions::reference();
    let facings = network_facings(
        be,
        &id_s,
        &permute_triangles(id_tris, &id_perm),
        FacingChoice::Auto,
        &pose_s,
        &permute_triangles(pose_tris, &pose_perm),
        FacingChoice::Auto,
        &base,
    )?;
    let out = transfer_with(be, &id_s, &[&pose_s], &facings.apply(&base))?.remove(0);
    Ok((unpermute_points(&out, &id_perm), facings))
}

impl Rows {
    /// Counts a row's facings that are not the kit's (+z), and doubtful ones.
    fn note_facings(&mut self, row: &'static str, f: &Facings) {
        if f.identity != Facing::PlusZ || f.pose != Facing::PlusZ {
            *self.turned.entry(row).or_default() += 1;
            self.turned_pairs.push(json!({"row": row, "pair": self.pair,
                "identity": f.identity.name(), "pose": f.pose.name()}));
        }
        if f.doubt.is_some() {
            *self.doubtful.entry(row).or_default() += 1;
        }
    }
}

/// Share of the vertices kept on the sparse side of the density rows' plane.
const SPARSE_FRACTION: f64 = 0.25;

/// What scores one pair: the model (or the oracle) on the backend, and the run's switches.
struct Scorer<'a> {
    args: &'a Args,
    be: &'a mut dyn npt_core::Backend,
    /// The correspondence network, unless `--no-learned` or `--oracle`.
    corr: Option<&'a mut dyn npt_core::corr::CorrBackend>,
    triangles: &'a [[u32; 3]],
}

impl Scorer<'_> {
    fn predict(
        &mut self,
        identity: (&[Vec3], &[[u32; 3]]),
        pose: (&[Vec3], &[[u32; 3]]),
        truth: &[Vec3],
        rng: &mut SplitMix64,
    ) -> Result<(Vec<Vec3>, Facings)> {
        if self.args.oracle {
            let fixed = Facings {
                identity: Facing::PlusZ,
                pose: Facing::PlusZ,
                doubt: None,
            };
            Ok((truth.to_vec(), fixed))
        } else {
            predict(self.be, identity, pose, rng)
        }
    }

    /// The model's row, the references and (unless `--no-density`) the density rows for one pair;
    /// returns the tools' output for it (refined unless `--no-refine`).
    fn score(
        &mut self,
        rows: &mut Rows,
        index: usize,
        set: BenchmarkSet,
        m: &PairMeshes,
    ) -> Result<Vec<Vec3>> {
        let gt = &m.ground_truth.positions;
        rows.pair = index;
        let mut rng = SplitMix64::new(0x5eed_0000 + index as u64);
        let pose_pts = if self.args.noise > 0.0 {
            let field = normal_field(&mut rng, m.pose.positions.len());
            add_noise(&m.pose.positions, &field, self.args.noise as f32)
        } else {
            m.pose.positions.clone()
        };
        let (pred, facings) = self.predict(
            (&m.identity.positions, self.triangles),
            (&pose_pts, self.triangles),
            gt,
            &mut rng,
        )?;
        rows.note_facings("network", &facings);
        let model = rows.model.at(set);
        model.add(&pred, gt)?;
        model.add_edge(self.triangles, &pred, &m.identity.positions);
        let mut output = pred.clone();
        if !self.args.no_refine {
            output = Refiner::new(&m.identity.positions, self.triangles, DEFAULT_SMOOTHING)
                .and_then(|r| r.refine(&pred))
                .context("refinement")?;
            let refined = rows.refined.at(set);
            refined.add(&output, gt)?;
            refined.add_edge(self.triangles, &output, &m.identity.positions);
        }
        if !self.args.no_density {
            self.score_density(rows, index, set, m, &pose_pts, &mut rng)?;
        }
        if !self.args.oracle {
            self.score_shared_topology(rows, set, m, &pose_pts)?;
        }
        if let Some(corr) = self.corr.as_deref_mut() {
            let (learned, semantic) = learned_rows(
                rows,
                corr,
                self.args,
                set,
                m,
                self.triangles,
                &pose_pts,
                &output,
                &mut rng,
                self.be,
            )?;
            if !self.args.no_refine {
                choose(
                    rows,
                    (set, index),
                    m,
                    &semantic,
                    [&output, &learned[0], &learned[1]],
                    self.args.per_pair.is_some(),
                )?;
            }
        }
        rows.truth
            .at(set)
            .add_edge(self.triangles, gt, &m.identity.positions);
        rows.noop.at(set).add(&m.identity.positions, gt)?;
        rows.copy.at(set).add(&m.pose.positions, gt)?;
        Ok(output)
    }

    /// The vertex-order route as `npt transfer` takes it for two bodies of one template (facings
    /// from `npt_runtime::facing::order_facings`), and the same with the kit's facings fixed.
    fn score_shared_topology(
        &mut self,
        rows: &mut Rows,
        set: BenchmarkSet,
        m: &PairMeshes,
        pose_pts: &[Vec3],
    ) -> Result<()> {
        let (gt, identity) = (&m.ground_truth.positions, &m.identity.positions);
        let base = TransferOptions::reference();
        let auto = FacingChoice::Auto;
        let found = order_facings(identity, self.triangles, auto, pose_pts, auto, &base);
        rows.note_facings("shared_topology", &found);
        let rt = RotationTransfer::new(identity, self.triangles, RotationOptions::default())
            .context("rotation transfer")?;
        let solve = |opts: &TransferOptions| -> Result<Vec<Vec3>> {
            let targets = pose_in_identity_frame(identity, pose_pts, opts)?;
            rt.transfer(&targets, None).context("rotation transfer")
        };
        let shared = solve(&found.apply(&base))?;
        // The same placement gives the same result: solved again only where the facings differ.
        let fixed = if found.apply(&base) == base {
            shared.clone()
        } else {
            solve(&base)?
        };
        for (row, out) in [
            (&mut rows.shared_topology, &shared),
            (&mut rows.shared_fixed_facing, &fixed),
        ] {
            let score = row.at(set);
            score.add(out, gt)?;
            score.add_edge(self.triangles, out, identity);
        }
        Ok(())
    }

    /// Meshes from other tools: the identity denser on one side of a random plane than on the
    /// other (ground truth: the same vertices), the pose mesh so, and the pose mesh subdivided
    /// (four times the triangles). Seeds differ per pair and per row.
    fn score_density(
        &mut self,
        rows: &mut Rows,
        index: usize,
        set: BenchmarkSet,
        m: &PairMeshes,
        pose_pts: &[Vec3],
        rng: &mut SplitMix64,
    ) -> Result<()> {
        let gt = &m.ground_truth.positions;
        let seed = 0xde5_0000 + index as u64 * 4;
        let (id_sub, kept) = plane_subset(&m.identity, SPARSE_FRACTION, seed);
        let gt_sub: Vec<Vec3> = kept.iter().map(|&i| gt[i as usize]).collect();
        let posed = m.identity.with_positions(pose_pts.to_vec());
        let (pose_sub, _) = plane_subset(&posed, SPARSE_FRACTION, seed + 1);
        let pose_fine = subdivide(&m.pose.with_positions(pose_pts.to_vec()));
        let cases = [
            (
                "density_identity",
                &mut rows.density_identity,
                (&id_sub.positions[..], &id_sub.triangles[..]),
                (pose_pts, &m.pose.triangles[..]),
                &gt_sub,
            ),
            (
                "density_pose",
                &mut rows.density_pose,
                (&m.identity.positions[..], &m.identity.triangles[..]),
                (&pose_sub.positions[..], &pose_sub.triangles[..]),
                gt,
            ),
            (
                "subdivided_pose",
                &mut rows.subdivided_pose,
                (&m.identity.positions[..], &m.identity.triangles[..]),
                (&pose_fine.positions[..], &pose_fine.triangles[..]),
                gt,
            ),
        ];
        let mut noted = Vec::with_capacity(cases.len());
        for (name, row, identity, pose, truth) in cases {
            let triangles = identity.1;
            let identity = identity.0;
            let (p, facings) = self.predict((identity, triangles), pose, truth, rng)?;
            noted.push((name, facings));
            let score = row.at(set);
            score.add(&p, truth)?;
            score.add_edge(triangles, &p, identity);
        }
        for (name, facings) in noted {
            rows.note_facings(name, &facings);
        }
        Ok(())
    }
}

/// The learned-correspondence rows of one pair: the pose in a shuffled vertex order, matched to
/// the identity through the correspondence network, then rotation transfer; once re-matched from
/// its own transfers, once from `network` (the tools' network result) as the first guess.
/// Returns both results (identity order and frame) and what the choice rules read: the
/// identity's canonical coordinates, the shuffled pose and its canonical coordinates.
#[allow(clippy::too_many_arguments)]
fn learned_rows(
    rows: &mut Rows,
    corr: &mut dyn npt_core::corr::CorrBackend,
    args: &Args,
    set: BenchmarkSet,
    m: &PairMeshes,
    triangles: &[[u32; 3]],
    pose_pts: &[Vec3],
    network: &[Vec3],
    rng: &mut SplitMix64,
    be: &mut dyn npt_core::Backend,
) -> Result<([Vec<Vec3>; 2], Semantic)> {
    let gt = &m.ground_truth.positions;
    let identity = &m.identity.positions;
    let perm = rng.permutation(pose_pts.len());
    let pose_s = permute_points(pose_pts, &perm);
    // The learned route's facings, as the pipeline finds them on it (the network's search).
    let facings = network_facings(
        be,
        identity,
        triangles,
        FacingChoice::Auto,
        &pose_s,
        &permute_triangles(&m.pose.triangles, &perm),
        FacingChoice::Auto,
        &TransferOptions::reference(),
    )?;
    rows.note_facings("learned", &facings);
    let opts = facings.apply(&TransferOptions::reference());
    let rotation = RotationOptions {
        rings: args.corr_rings,
        smoothing: args.corr_smoothing,
        ..RotationOptions::default()
    };
    let mut lt = LearnedTransfer::new(corr, identity, triangles, &opts, rotation)
        .context("learned correspondence")?;
    lt.sure = args.corr_sure;
    let matched = lt
        .match_pose(corr, &pose_s, &opts)
        .context("learned correspondence")?;
    let from_network = lt
        .sharpen_from(
            matched.clone(),
            Some(network),
            &pose_s,
            &opts,
            args.corr_rounds.max(1),
            args.corr_weight,
        )
        .context("learned correspondence")?;
    let matched = lt
        .sharpen(matched, &pose_s, &opts, args.corr_rounds, args.corr_weight)
        .context("learned correspondence")?;
    rows.learned_sure.0 += matched.sure_share();
    rows.learned_sure.1 += 1;
    let robust = |m| {
        lt.reweight(m, &pose_s, &opts, args.corr_robust, args.corr_robust_scale)
            .context("learned correspondence")
    };
    let (matched, from_network) = (robust(matched)?, robust(from_network)?);
    let mut outs = Vec::with_capacity(2);
    for (row, m) in [
        (&mut rows.learned, &matched),
        (&mut rows.learned_network_guess, &from_network),
    ] {
        let out = lt
            .transfer_many(m, &[&pose_s], &opts, None)
            .context("learned correspondence")?
            .remove(0);
        let score = row.at(set);
        score.add(&out, gt)?;
        score.add_edge(triangles, &out, identity);
        outs.push(out);
    }
    let guess = outs.pop().unwrap_or_default();
    let learned = outs.pop().unwrap_or_default();
    let semantic = Semantic {
        identity_canonical: lt.identity_canonical().to_vec(),
        pose: pose_s,
        pose_canonical: matched.pose_canonical,
        opts,
    };
    Ok(([learned, guess], semantic))
}

/// What the choice figures of a pair read: the pose in its shuffled order, and both meshes' canonical
/// coordinates ([`npt_geom::metrics::semantic_fit`]).
struct Semantic {
    identity_canonical: Vec<Vec3>,
    /// The pose mesh in the order the coordinates are in (shuffled).
    pose: Vec<Vec3>,
    pose_canonical: Vec<Vec3>,
    /// Where the learned route placed the meshes (its facings).
    opts: TransferOptions,
}

/// The `selected` and `best_candidate` rows of one pair from its candidate results (refined
/// network, learned, learned from the network's guess).
fn choose(
    rows: &mut Rows,
    (set, index): (BenchmarkSet, usize),
    m: &PairMeshes,
    semantic: &Semantic,
    candidates: [&[Vec3]; 3],
    per_pair: bool,
) -> Result<()> {
    use npt_geom::metrics::{edge_distortion, pmd, semantic_fit, surface_fit};
    let gt = &m.ground_truth.positions;
    let identity = &m.identity.positions;
    // The surface fit reads no vertex order: the shuffled pose serves both figures.
    let pose = pose_in_identity_frame(identity, &semantic.pose, &semantic.opts)?;
    let fits = candidates.map(|c| surface_fit(c, &pose));
    let pmds = candidates.map(|c| pmd(c, gt));
    let by_fit = npt_runtime::pipeline::choose_by_fit(fits.map(|f| f.unwrap_or(f64::INFINITY)));
    let by_truth = (0..candidates.len())
        .min_by(|&a, &b| {
            let p = |k: usize| pmds[k].unwrap_or(f64::INFINITY);
            p(a).total_cmp(&p(b))
        })
        .unwrap_or(0);
    rows.selected_counts[by_fit] += 1;
    if per_pair {
        let names = ["refined", "learned", "learned_network_guess"];
        let figures: Vec<serde_json::Value> = (0..candidates.len())
            .map(|k| {
                let c = candidates[k];
                json!({"candidate": names[k], "pmd_e4": pmds[k].map(|p| p * 1e4),
                    "fit_m": fits[k],
                    "semantic_fit_m": semantic_fit(c, &semantic.identity_canonical, &pose,
                        &semantic.pose_canonical),
                    "edge_distortion": edge_distortion(&m.identity.triangles, c, identity)})
            })
            .collect();
        rows.per_pair
            .push(json!({"set": set.as_str(), "index": index, "candidates": figures}));
    }
    for (row, k) in [
        (&mut rows.selected, by_fit),
        (&mut rows.best_candidate, by_truth),
    ] {
        let score = row.at(set);
        score.add(candidates[k], gt)?;
        score.add_edge(&m.identity.triangles, candidates[k], identity);
    }
    Ok(())
}

/// Deformation Transfer on one pair: it also gets the third mesh and the shared topology.
fn score_dt(
    rows: &mut Rows,
    kit: &Kit,
    index: usize,
    pair: &BenchmarkPair,
    m: &PairMeshes,
) -> Result<()> {
    let (third_id, third_pose) = pair.third_mesh();
    let third = kit.posed(third_id, third_pose)?;
    let t = std::time::Instant::now();
    // Skinning leaves a few sliver triangles in the source reference; plain DT blows up on them,
    // so they are skipped (npt_deform::dt documents the tolerance).
    let solver = npt_deform::dt::DeformationTransfer::with_options(
        kit.triangles(),
        &m.identity.positions,
        npt_deform::dt::Options::skip(npt_deform::dt::SLIVER_TOLERANCE),
    )
    .with_context(|| format!("deformation transfer setup, pair {index}"))?;
    let t1 = std::time::Instant::now();
    let out = solver
        .transfer(&third.positions, &m.pose.positions)
        .with_context(|| format!("deformation transfer, pair {index}"))?;
    rows.dt_seconds.0 += (t1 - t).as_secs_f64();
    rows.dt_seconds.1 += t1.elapsed().as_secs_f64();
    rows.dt.at(pair.set).add(&out, &m.ground_truth.positions)?;
    Ok(())
}

/// The first `limit` pairs of each set, with their manifest indices (which seed their shuffles).
fn select_pairs(kit: &Kit, limit: Option<usize>) -> Vec<(usize, &BenchmarkPair)> {
    let mut per_set: BTreeMap<BenchmarkSet, usize> = BTreeMap::new();
    kit.benchmark()
        .iter()
        .enumerate()
        .filter(|(_, p)| {
            let n = per_set.entry(p.set).or_default();
            *n += 1;
            limit.is_none_or(|l| *n <= l)
        })
        .collect()
}

fn progress(len: usize, json: bool) -> ProgressBar {
    let bar = ProgressBar::new(len as u64);
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} pairs, {per_sec}, eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_prefix("eval");
    if json {
        bar.set_draw_target(indicatif::ProgressDrawTarget::stderr());
    }
    bar
}

/// Pose / identity / result / ground-truth OBJs of a pair, for pictures.
fn dump(dir: &Path, tag: &str, m: &PairMeshes, pred: &[Vec3]) -> Result<()> {
    for (name, mesh) in [
        ("pose", m.pose.clone()),
        ("identity", m.identity.clone()),
        ("result", m.identity.with_positions(pred.to_vec())),
        ("gt", m.ground_truth.clone()),
    ] {
        let p = dir.join(format!("{tag}_{name}.obj"));
        save_mesh(&mesh, &p).with_context(|| format!("cannot write {}", p.display()))?;
    }
    Ok(())
}

pub fn run(a: Args) -> Result<()> {
    let kit_path = npt_runtime::locate_kit(a.kit.as_deref())?;
    let kit = Kit::load(&kit_path)
        .with_context(|| format!("cannot load body kit {}", kit_path.display()))?;
    let (weights, wpath) = a.model.load()?;
    let mut be = backend::open(&a.backend, &weights.network)?;
    let corr_path = npt_runtime::resolve_corr_weights(a.corr_weights.as_deref());
    let mut corr = if a.no_learned || a.oracle {
        None
    } else {
        let w = npt_runtime::load_corr_weights(&corr_path)?;
        Some(backend::open_corr(&a.backend, &w.network)?)
    };
    if let Some(d) = &a.dump {
        std::fs::create_dir_all(d).with_context(|| format!("cannot create {}", d.display()))?;
    }
    let pairs = select_pairs(&kit, a.limit);
    if pairs.is_empty() {
        bail!(
            "no benchmark pairs to score (--limit {:?})",
            a.limit.unwrap_or(0)
        );
    }
    let bar = progress(pairs.len(), a.json);
    let mut rows = Rows::default();
    let mut fit = if a.no_fit || a.oracle {
        None
    } else {
        Some(super::eval_fit::FitRows::new(&kit)?)
    };
    let t0 = std::time::Instant::now();
    let mut scorer = Scorer {
        args: &a,
        be: be.as_mut(),
        corr: match corr.as_mut() {
            Some(c) => Some(c.as_mut()),
            None => None,
        },
        triangles: kit.triangles(),
    };
    let mut stylized = if a.no_stylized || a.oracle {
        None
    } else {
        let fit = match &fit {
            Some(_) => Some(super::eval_fit::FitRows::new(&kit)?),
            None => None,
        };
        Some((Rows::default(), fit))
    };
    for (index, pair) in &pairs {
        if let Some((rows, fit)) = stylized.as_mut() {
            let m = stylized_pair(&kit, *index, pair)?;
            let pred = scorer.score(rows, *index, pair.set, &m)?;
            if let Some(f) = fit.as_mut() {
                f.score(pair.set, &m)
                    .with_context(|| format!("stylized fit rows, pair {index}"))?;
                if let Some(c) = scorer.corr.as_deref_mut() {
                    f.score_shuffled(pair.set, *index, &m, &mut *scorer.be, c, &pred)
                        .with_context(|| format!("stylized shuffled fit row, pair {index}"))?;
                }
            }
        }
        let m = kit.pair_meshes(pair)?;
        let done = rows.model.get(pair.set).map_or(0, |s| s.scored());
        let pred = scorer.score(&mut rows, *index, pair.set, &m)?;
        if let Some(f) = fit.as_mut() {
            f.score(pair.set, &m)
                .with_context(|| format!("fit rows, pair {index}"))?;
            if let Some(c) = scorer.corr.as_deref_mut() {
                f.score_shuffled(pair.set, *index, &m, &mut *scorer.be, c, &pred)
                    .with_context(|| format!("shuffled fit row, pair {index}"))?;
            }
        }
        if let Some(dir) = a.dump.as_ref().filter(|_| done < a.dump_count) {
            dump(dir, &format!("{}_{done:02}", pair.set.as_str()), &m, &pred)?;
        }
        if a.baseline.is_some() {
            score_dt(&mut rows, &kit, *index, pair, &m)?;
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    if let Some(path) = &a.per_pair {
        let lines: Vec<String> = rows.per_pair.iter().map(|v| v.to_string()).collect();
        std::fs::write(path, lines.join("\n") + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    let report = Report {
        args: &a,
        rows: &rows,
        fit: fit.as_ref(),
        backend: be.describe(),
        corr: corr.as_ref().map(|c| (c.describe(), corr_path.clone())),
        weights: &wpath,
        variant: weights.config().variant,
        seconds: t0.elapsed().as_secs_f64(),
    };
    let styled = stylized.as_ref().map(|(rows, fit)| Report {
        rows,
        fit: fit.as_ref(),
        ..report.clone()
    });
    if a.json {
        let mut v = report.json();
        if let Some(s) = &styled {
            v["stylized"] = s.json();
        }
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        report.print();
        if let Some(s) = &styled {
            println!("\nstylized identities (head x0.8-1.8, limbs x0.7-1.4; ground truth the stylized body)");
            s.print();
        }
    }
    Ok(())
}

/// Pair `index` with its identity stylized (proportions drawn from a seed of the pair's manifest
/// index): the identity mesh and the ground truth are the stylized body, the pose mesh as it was.
fn stylized_pair(kit: &Kit, index: usize, pair: &BenchmarkPair) -> Result<PairMeshes> {
    let p = npt_body::Proportions::draw(&mut SplitMix64::new(0x5717_0000 + index as u64));
    let (gt_identity, gt_pose) = pair.ground_truth();
    Ok(PairMeshes {
        identity: kit.stylized_posed(pair.identity, &p, pair.identity_pose)?,
        pose: kit.posed(pair.pose_identity, pair.pose)?,
        ground_truth: kit.stylized_posed(gt_identity, &p, gt_pose)?,
    })
}

/// The finished run, as JSON or as a table.
#[derive(Clone)]
struct Report<'a> {
    args: &'a Args,
    rows: &'a Rows,
    /// The fit rows, unless `--no-fit`.
    fit: Option<&'a super::eval_fit::FitRows>,
    backend: String,
    /// The correspondence network's engine and file, when the learned rows ran.
    corr: Option<(String, PathBuf)>,
    weights: &'a Path,
    variant: npt_core::Variant,
    seconds: f64,
}

impl Report<'_> {
    fn label(&self) -> &'static str {
        if self.args.oracle {
            "oracle (ground truth)"
        } else {
            "network (raw)"
        }
    }

    /// `{set}_pmd_e4`, `{set}_mm`, `{set}_edge_distortion` for every set the row has.
    fn row(m: &SetScores) -> serde_json::Value {
        let mut o = serde_json::Map::new();
        for set in BenchmarkSet::ALL {
            let s = set.as_str();
            let Some(score) = m.get(set) else { continue };
            if let (Some(p), Some(mm)) = (score.pmd_e4(), score.mm()) {
                o.insert(format!("{s}_pmd_e4"), json!(p));
                o.insert(format!("{s}_mm"), json!(mm));
            }
            if let Some(d) = score.edge_distortion() {
                o.insert(format!("{s}_edge_distortion"), json!(d));
            }
        }
        serde_json::Value::Object(o)
    }

    fn counts(&self) -> BTreeMap<&'static str, usize> {
        BenchmarkSet::ALL
            .iter()
            .filter_map(|&s| Some((s.as_str(), self.rows.model.get(s)?.scored())))
            .collect()
    }

    /// What `npt transfer` writes by default for meshes of no shared topology (the benchmark's
    /// shuffled pairs): the body model's fit from canonical coordinates, the refined network
    /// where that fit stays over `TRUSTED_RESIDUAL` (the pipeline's fallback); without the fit
    /// rows the network refined onto the identity's surface, or the raw network with
    /// `--no-refine`; the oracle under `--oracle`.
    fn default_row(&self) -> (&'static str, &SetScores) {
        if let Some(f) = self
            .fit
            .filter(|f| f.shuffled_pairs() > 0 && !self.args.no_refine)
        {
            ("fit, network where the fit stays far", &f.default)
        } else if self.args.oracle {
            ("oracle (ground truth)", &self.rows.model)
        } else if self.args.no_refine {
            ("network (raw)", &self.rows.model)
        } else {
            ("network + refinement", &self.rows.refined)
        }
    }

    fn json(&self) -> serde_json::Value {
        let (a, r) = (self.args, self.rows);
        // Top level: exactly what the tools do by default; every path is also a named row.
        let (pipeline, default) = self.default_row();
        let mut v = Self::row(default);
        v["pipeline"] = json!(pipeline);
        v["raw"] = Self::row(&r.model);
        v["pairs"] = json!(self.counts());
        v["noop"] = Self::row(&r.noop);
        v["pose_copy"] = Self::row(&r.copy);
        v["ground_truth"] = Self::row(&r.truth);
        if !a.no_refine {
            v["refined"] = Self::row(&r.refined);
        }
        if !a.oracle {
            v["shared_topology"] = Self::row(&r.shared_topology);
            v["shared_topology_fixed_facing"] = Self::row(&r.shared_fixed_facing);
        }
        if let Some(f) = self.fit {
            v["fit_template_order"] = Self::row(&f.template_order);
            v["fit_residual_mm"] = json!(f.residual_mm());
            v["fit_seconds_per_pair"] = json!(f.seconds / f.template_order_pairs().max(1) as f64);
            if f.shuffled_pairs() > 0 {
                v["fit"] = Self::row(&f.shuffled);
                v["fit_shuffled_residual_mm"] = json!(f.shuffled_residual_mm());
                v["fit_untrusted"] = json!(f.untrusted);
                v["fit_pairs"] = json!(f.per_pair);
                v["fit_shuffled_seconds_per_pair"] =
                    json!(f.shuffled_seconds / f.shuffled_pairs() as f64);
            }
        }
        v["turned"] = json!(r.turned);
        v["turned_pairs"] = json!(r.turned_pairs);
        v["facing_doubtful"] = json!(r.doubtful);
        if let Some((engine, path)) = &self.corr {
            v["learned"] = Self::row(&r.learned);
            v["learned_network_guess"] = Self::row(&r.learned_network_guess);
            v["learned_sure_share"] = json!(r.learned_sure.0 / r.learned_sure.1.max(1) as f64);
            if !a.no_refine {
                v["selected"] = Self::row(&r.selected);
                let [refined, learned, guess] = r.selected_counts;
                v["selected_counts"] = json!({"refined": refined, "learned": learned,
                    "learned_network_guess": guess});
                v["best_candidate"] = Self::row(&r.best_candidate);
            }
            v["corr_sure_m"] = json!(a.corr_sure);
            v["corr_backend"] = json!(engine);
            v["corr_weights"] = json!(path);
        }
        if !a.no_density {
            v["density_identity"] = Self::row(&r.density_identity);
            v["density_pose"] = Self::row(&r.density_pose);
            v["subdivided_pose"] = Self::row(&r.subdivided_pose);
        }
        if a.baseline.is_some() {
            let mut pairs = 0;
            for set in BenchmarkSet::ALL {
                let Some(score) = r.dt.get(set) else { continue };
                pairs += score.scored();
                let s = set.as_str();
                if let (Some(p), Some(mm)) = (score.pmd_e4(), score.mm()) {
                    v[format!("dt_{s}_pmd_e4")] = json!(p);
                    v[format!("dt_{s}_mm")] = json!(mm);
                }
            }
            let n = pairs.max(1) as f64;
            v["dt_factor_ms"] = json!(r.dt_seconds.0 / n * 1e3);
            v["dt_transfer_ms"] = json!(r.dt_seconds.1 / n * 1e3);
        }
        v["backend"] = json!(self.backend);
        v["adapter"] = json!(self.backend);
        v["weights"] = json!(self.weights);
        v["variant"] = json!(self.variant);
        v["noise"] = json!(a.noise);
        v["oracle"] = json!(a.oracle);
        v["seconds"] = json!(self.seconds);
        v
    }

    fn print(&self) {
        let (a, r) = (self.args, self.rows);
        println!(
            "weights {} ({}), backend {}, noise {}, {:.1} s",
            self.weights.display(),
            self.variant,
            self.backend,
            a.noise,
            self.seconds
        );
        let counts = self.counts();
        let header = || {
            print!("{:<24}", "method");
            for s in BenchmarkSet::ALL.map(|s| s.as_str()) {
                print!(
                    "{:>26}",
                    format!("{s} ({})", counts.get(s).copied().unwrap_or(0))
                );
            }
            println!();
        };
        let density = [
            ("raw, identity 1:4 sides", &r.density_identity),
            ("raw, pose 1:4 sides", &r.density_pose),
            ("raw, pose subdivided", &r.subdivided_pose),
        ];
        println!(
            "default pipeline (the JSON's top level): {}",
            self.default_row().0
        );
        println!("PMD x 1e-4 (mean vertex distance, mm)");
        header();
        let mut rows = vec![(self.label(), &r.model)];
        if !a.no_refine {
            rows.push(("network + refinement", &r.refined));
        }
        if !a.oracle {
            rows.push(("shared topology", &r.shared_topology));
            rows.push(("shared t., +z fixed (diag.)", &r.shared_fixed_facing));
        }
        if let Some(f) = self.fit {
            rows.push(("fit, template order", &f.template_order));
            if f.shuffled_pairs() > 0 {
                rows.push(("fit, shuffled (canonical)", &f.shuffled));
            }
        }
        if self.corr.is_some() {
            rows.push(("learned corr.", &r.learned));
            rows.push(("learned, network guess", &r.learned_network_guess));
            if !a.no_refine {
                rows.push(("best fit (--corr. best)", &r.selected));
                rows.push(("best candidate (by GT)", &r.best_candidate));
            }
        }
        rows.extend([("no-op (identity mesh)", &r.noop), ("pose copy", &r.copy)]);
        if a.baseline.is_some() {
            rows.push(("deformation transfer", &r.dt));
        }
        if !a.no_density {
            rows.extend(density);
        }
        print_rows(&rows, |s| {
            Some(format!("{:.3} ({:.1} mm)", s.pmd_e4()?, s.mm()?))
        });
        println!("edge-length distortion against the identity mesh (needs no ground truth)");
        let mut rows = vec![(self.label(), &r.model)];
        if !a.no_refine {
            rows.push(("network + refinement", &r.refined));
        }
        if !a.oracle {
            rows.push(("shared topology", &r.shared_topology));
        }
        if let Some(f) = self.fit {
            rows.push(("fit, template order", &f.template_order));
            if f.shuffled_pairs() > 0 {
                rows.push(("fit, shuffled (canonical)", &f.shuffled));
            }
        }
        if self.corr.is_some() {
            rows.push(("learned corr.", &r.learned));
            rows.push(("learned, network guess", &r.learned_network_guess));
            if !a.no_refine {
                rows.push(("best fit (--corr. best)", &r.selected));
            }
        }
        rows.push(("ground truth", &r.truth));
        if !a.no_density {
            rows.extend(density);
        }
        print_rows(&rows, |s| Some(format!("{:.4}", s.edge_distortion()?)));
        let list = |m: &BTreeMap<&str, usize>| {
            let v: Vec<String> = m.iter().map(|(k, n)| format!("{k} {n}")).collect();
            if v.is_empty() {
                "none".to_string()
            } else {
                v.join(", ")
            }
        };
        println!(
            "pairs with a facing other than the kit's +z (turned): {}; doubtful: {}",
            list(&r.turned),
            list(&r.doubtful)
        );
        if let Some((engine, path)) = &self.corr {
            println!(
                "learned correspondence: {} on {}; {:.1}% of identity vertices matched within {} m",
                path.display(),
                engine,
                100.0 * r.learned_sure.0 / r.learned_sure.1.max(1) as f64,
                a.corr_sure
            );
        }
        let dt_pairs: usize = BenchmarkSet::ALL
            .iter()
            .filter_map(|&s| r.dt.get(s).map(Score::scored))
            .sum();
        if dt_pairs > 0 {
            let n = dt_pairs as f64;
            println!(
                "deformation transfer: {:.1} ms factorization + {:.1} ms transfer per pair",
                r.dt_seconds.0 / n * 1e3,
                r.dt_seconds.1 / n * 1e3
            );
        }
    }
}

/// One line per row, one column per set: `cell` of the set's score, "-" where there is none.
fn print_rows(rows: &[(&str, &SetScores)], cell: impl Fn(&Score) -> Option<String>) {
    for (name, m) in rows {
        print!("{name:<24}");
        for set in BenchmarkSet::ALL {
            let text = m.get(set).and_then(&cell).unwrap_or_else(|| "-".into());
            print!("{text:>26}");
        }
        println!();
    }
}
