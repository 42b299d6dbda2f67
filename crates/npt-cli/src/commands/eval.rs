//! `npt eval`: the seen / unseen / wide-unseen benchmark on the Anny body kit, PMD as the reference.

use crate::backend::{self, BackendArgs};
use anyhow::{bail, Context, Result};
use glam::Vec3;
use indicatif::{ProgressBar, ProgressStyle};
use npt_body::{BenchmarkSet, Kit};
use npt_core::mesh::density::{plane_subset, subdivide};
use npt_core::mesh::save_mesh;
use npt_core::metrics::{edge_distortion, mean_vertex_distance, pmd};
use npt_core::normalize::bbox_diagonal;
use npt_core::resample::SplitMix64;
use npt_core::transfer::{transfer_with, TransferOptions};
use serde_json::json;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Evaluate a model on the benchmark pairs of the body kit.
///
/// Every pair is posed in Rust from the kit, the identity's and the pose's vertex orders are shuffled
/// independently (as the paper does), the model runs, its output is un-shuffled and compared with the
/// ground truth: PMD = mean((pred - gt)^2) over the V x 3 array after centring both on their
/// bounding-box centres, reported x 1e-4, with the mean vertex distance in millimetres beside it.
/// Reference rows on the same pairs: "no-op" (output = identity mesh) and "pose copy" (output = pose
/// mesh, possible because the kit shares one topology).
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Examples:\n  npt eval --json\n  npt eval --weights my.safetensors --noise 0.01\n  npt eval --limit 8   # quick look: 8 pairs per set"
)]
pub struct Args {
    #[command(flatten)]
    pub model: crate::weights::ModelArgs,
    /// Body kit (safetensors) holding the benchmark manifest.
    #[arg(long, default_value = "assets/kit/anny_kit.safetensors")]
    pub kit: PathBuf,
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
    /// Use the ground truth as the prediction (sanity check: must give exactly 0).
    #[arg(long)]
    pub oracle: bool,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Write pose / identity / result / ground-truth OBJs of the first `--dump-count` pairs of each
    /// set into this folder (for pictures).
    #[arg(long)]
    pub dump: Option<PathBuf>,
    #[arg(long, default_value_t = 2)]
    pub dump_count: usize,
    #[command(flatten)]
    pub backend: BackendArgs,
}

#[derive(Default)]
struct Acc {
    pmd: f64,
    mm: f64,
    /// Sum of edge-length distortions against the identity mesh, and how many pairs had one.
    edge: f64,
    edge_n: usize,
    n: usize,
}

impl Acc {
    fn add(&mut self, pred: &[Vec3], gt: &[Vec3]) -> Result<()> {
        self.pmd += pmd(pred, gt).context("prediction and ground truth differ in size")?;
        self.mm += mean_vertex_distance(pred, gt).unwrap_or(0.0) * 1e3;
        self.n += 1;
        Ok(())
    }
    fn add_edge(&mut self, triangles: &[[u32; 3]], pred: &[Vec3], identity: &[Vec3]) {
        if let Some(d) = edge_distortion(triangles, pred, identity) {
            self.edge += d;
            self.edge_n += 1;
        }
    }
    fn edge_distortion(&self) -> Option<f64> {
        (self.edge_n > 0).then(|| self.edge / self.edge_n as f64)
    }
    fn pmd_e4(&self) -> f64 {
        self.pmd / self.n.max(1) as f64 * 1e4
    }
    fn mm(&self) -> f64 {
        self.mm / self.n.max(1) as f64
    }
}

fn shuffled(points: &[Vec3], perm: &[u32]) -> Vec<Vec3> {
    perm.iter().map(|&i| points[i as usize]).collect()
}

/// One transfer as the paper evaluates it: both meshes in independent random vertex orders, the
/// output put back into the identity's order.
fn predict(
    be: &mut dyn npt_core::Backend,
    identity: &[Vec3],
    pose: &[Vec3],
    rng: &mut SplitMix64,
) -> Result<Vec<Vec3>> {
    let id_perm = rng.permutation(identity.len());
    let pose_perm = rng.permutation(pose.len());
    let id_s = shuffled(identity, &id_perm);
    let pose_s = shuffled(pose, &pose_perm);
    let out = transfer_with(be, &id_s, &[&pose_s], &TransferOptions::reference())?.remove(0);
    // Un-shuffle: output vertex k belongs to identity vertex id_perm[k].
    let mut pred = vec![Vec3::ZERO; out.len()];
    for (k, &i) in id_perm.iter().enumerate() {
        pred[i as usize] = out[k];
    }
    Ok(pred)
}

/// Share of the vertices kept on the sparse side of the density rows' plane.
const SPARSE_FRACTION: f64 = 0.25;

pub fn run(a: Args) -> Result<()> {
    let kit =
        Kit::load(&a.kit).with_context(|| format!("cannot load body kit {}", a.kit.display()))?;
    let (weights, wpath) = a.model.load()?;
    let mut be = backend::open(&a.backend, &weights.network)?;

    if let Some(d) = &a.dump {
        std::fs::create_dir_all(d).with_context(|| format!("cannot create {}", d.display()))?;
    }
    let mut per_set: BTreeMap<&'static str, usize> = BTreeMap::new();
    let pairs: Vec<_> = kit
        .benchmark()
        .iter()
        .enumerate()
        .filter(|(_, p)| {
            let n = per_set.entry(p.set.as_str()).or_default();
            *n += 1;
            a.limit.is_none_or(|l| *n <= l)
        })
        .collect();
    if pairs.is_empty() {
        bail!(
            "no benchmark pairs to score (--limit {:?})",
            a.limit.unwrap_or(0)
        );
    }

    let bar = ProgressBar::new(pairs.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} pairs, {per_sec}, eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_prefix("eval");
    if a.json {
        bar.set_draw_target(indicatif::ProgressDrawTarget::stderr());
    }
    let mut model: BTreeMap<&str, Acc> = BTreeMap::new();
    let mut noop: BTreeMap<&str, Acc> = BTreeMap::new();
    let mut copy: BTreeMap<&str, Acc> = BTreeMap::new();
    // Only the edge distortion of the ground truth: what a perfect result scores on that figure.
    let mut truth: BTreeMap<&str, Acc> = BTreeMap::new();
    let mut dens_id: BTreeMap<&str, Acc> = BTreeMap::new();
    let mut dens_pose: BTreeMap<&str, Acc> = BTreeMap::new();
    let mut fine_pose: BTreeMap<&str, Acc> = BTreeMap::new();
    let mut dt: BTreeMap<&str, Acc> = BTreeMap::new();
    let mut dt_secs = (0.0f64, 0.0f64, 0usize); // factorization, transfer, pairs
    let t0 = std::time::Instant::now();
    for (index, pair) in &pairs {
        let set = pair.set.as_str();
        let identity = kit.posed(pair.identity, pair.identity_pose)?;
        let pose = kit.posed(pair.pose_identity, pair.pose)?;
        let gt = kit.posed(pair.identity, pair.pose)?;
        let mut rng = SplitMix64::new(0x5eed_0000 + *index as u64);
        let mut pose_pts = pose.positions.clone();
        if a.noise > 0.0 {
            let sigma = a.noise * f64::from(bbox_diagonal(&pose_pts));
            for p in &mut pose_pts {
                *p += Vec3::new(
                    rng.normal() as f32,
                    rng.normal() as f32,
                    rng.normal() as f32,
                ) * sigma as f32;
            }
        }
        let pred = if a.oracle {
            gt.positions.clone()
        } else {
            predict(be.as_mut(), &identity.positions, &pose_pts, &mut rng)?
        };
        let acc = model.entry(set).or_default();
        if let Some(dir) = a.dump.as_ref().filter(|_| acc.n < a.dump_count) {
            let tag = format!("{set}_{:02}", acc.n);
            for (name, m) in [
                ("pose", pose.clone()),
                ("identity", identity.clone()),
                ("result", identity.with_positions(pred.clone())),
                ("gt", gt.clone()),
            ] {
                let p = dir.join(format!("{tag}_{name}.obj"));
                save_mesh(&m, &p).with_context(|| format!("cannot write {}", p.display()))?;
            }
        }
        acc.add(&pred, &gt.positions)?;
        acc.add_edge(kit.triangles(), &pred, &identity.positions);
        if !a.no_density {
            // Meshes from other tools: the identity denser on one side of a random plane than on
            // the other (ground truth: the same vertices), the pose mesh so, and the pose mesh
            // subdivided (four times the triangles). Seeds differ per pair and per row.
            let seed = 0xde5_0000 + *index as u64 * 4;
            let (id_sub, kept) = plane_subset(&identity, SPARSE_FRACTION, seed);
            let gt_sub: Vec<Vec3> = kept.iter().map(|&i| gt.positions[i as usize]).collect();
            let posem = identity.with_positions(pose_pts.clone());
            let (pose_sub, _) = plane_subset(&posem, SPARSE_FRACTION, seed + 1);
            let pose_fine = subdivide(&pose.with_positions(pose_pts.clone()));
            // (row, identity points, pose points, ground truth, identity triangles)
            let rows = [
                (
                    &mut dens_id,
                    id_sub.positions.as_slice(),
                    pose_pts.as_slice(),
                    gt_sub.as_slice(),
                    id_sub.triangles.as_slice(),
                ),
                (
                    &mut dens_pose,
                    identity.positions.as_slice(),
                    pose_sub.positions.as_slice(),
                    gt.positions.as_slice(),
                    kit.triangles(),
                ),
                (
                    &mut fine_pose,
                    identity.positions.as_slice(),
                    pose_fine.positions.as_slice(),
                    gt.positions.as_slice(),
                    kit.triangles(),
                ),
            ];
            for (row, id_pts, pose_in, truth_pts, tris) in rows {
                let p = if a.oracle {
                    truth_pts.to_vec()
                } else {
                    predict(be.as_mut(), id_pts, pose_in, &mut rng)?
                };
                let r = row.entry(set).or_default();
                r.add(&p, truth_pts)?;
                r.add_edge(tris, &p, id_pts);
            }
        }
        truth
            .entry(set)
            .or_default()
            .add_edge(kit.triangles(), &gt.positions, &identity.positions);
        noop.entry(set)
            .or_default()
            .add(&identity.positions, &gt.positions)?;
        copy.entry(set)
            .or_default()
            .add(&pose.positions, &gt.positions)?;
        if a.baseline.is_some() {
            let (third_id, third_pose) = pair.third_mesh();
            let third = kit.posed(third_id, third_pose)?;
            let t = std::time::Instant::now();
            // Skinning leaves a few sliver triangles in the source reference; plain DT blows up on
            // them, so they are skipped (npt-dt documents the tolerance).
            let solver = npt_dt::DeformationTransfer::with_options(
                kit.triangles(),
                &identity.positions,
                npt_dt::Options::skip(npt_dt::SLIVER_TOLERANCE),
            )
            .with_context(|| format!("deformation transfer setup, pair {index}"))?;
            let t1 = std::time::Instant::now();
            let out = solver
                .transfer(&third.positions, &pose.positions)
                .with_context(|| format!("deformation transfer, pair {index}"))?;
            dt_secs.0 += (t1 - t).as_secs_f64();
            dt_secs.1 += t1.elapsed().as_secs_f64();
            dt_secs.2 += 1;
            dt.entry(set).or_default().add(&out, &gt.positions)?;
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let secs = t0.elapsed().as_secs_f64();

    let sets = [
        BenchmarkSet::Seen,
        BenchmarkSet::Unseen,
        BenchmarkSet::WideUnseen,
    ]
    .map(|s| s.as_str());
    let row = |m: &BTreeMap<&str, Acc>| {
        let mut o = serde_json::Map::new();
        for s in sets {
            if let Some(acc) = m.get(s) {
                if acc.n > 0 {
                    o.insert(format!("{s}_pmd_e4"), json!(acc.pmd_e4()));
                    o.insert(format!("{s}_mm"), json!(acc.mm()));
                }
                if let Some(d) = acc.edge_distortion() {
                    o.insert(format!("{s}_edge_distortion"), json!(d));
                }
            }
        }
        serde_json::Value::Object(o)
    };
    let counts: BTreeMap<&str, usize> = model.iter().map(|(k, v)| (*k, v.n)).collect();
    let label = if a.oracle {
        "oracle (ground truth)"
    } else {
        "npt"
    };
    if a.json {
        let mut v = row(&model);
        v["pairs"] = json!(counts);
        v["noop"] = row(&noop);
        v["pose_copy"] = row(&copy);
        v["ground_truth"] = row(&truth);
        if !a.no_density {
            v["density_identity"] = row(&dens_id);
            v["density_pose"] = row(&dens_pose);
            v["subdivided_pose"] = row(&fine_pose);
        }
        if a.baseline.is_some() {
            let d = row(&dt);
            for s in sets {
                if let Some(x) = d.get(format!("{s}_pmd_e4")) {
                    v[format!("dt_{s}_pmd_e4")] = x.clone();
                }
                if let Some(x) = d.get(format!("{s}_mm")) {
                    v[format!("dt_{s}_mm")] = x.clone();
                }
            }
            let n = dt_secs.2.max(1) as f64;
            v["dt_factor_ms"] = json!(dt_secs.0 / n * 1e3);
            v["dt_transfer_ms"] = json!(dt_secs.1 / n * 1e3);
        }
        v["backend"] = json!(be.describe());
        v["adapter"] = json!(be.describe());
        v["weights"] = json!(wpath);
        v["variant"] = json!(weights.config().variant);
        v["noise"] = json!(a.noise);
        v["oracle"] = json!(a.oracle);
        v["seconds"] = json!(secs);
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    println!(
        "weights {} ({}), backend {}, noise {}, {:.1} s",
        wpath.display(),
        weights.config().variant,
        be.describe(),
        a.noise,
        secs
    );
    println!("PMD x 1e-4 (mean vertex distance, mm)");
    print!("{:<24}", "method");
    for s in sets {
        print!(
            "{:>26}",
            format!("{s} ({})", counts.get(s).copied().unwrap_or(0))
        );
    }
    println!();
    let mut rows = vec![
        (label, &model),
        ("no-op (identity mesh)", &noop),
        ("pose copy", &copy),
    ];
    if a.baseline.is_some() {
        rows.push(("deformation transfer", &dt));
    }
    if !a.no_density {
        rows.push(("npt, identity 1:4 sides", &dens_id));
        rows.push(("npt, pose 1:4 sides", &dens_pose));
        rows.push(("npt, pose subdivided", &fine_pose));
    }
    for (name, m) in rows {
        print!("{name:<24}");
        for s in sets {
            match m.get(s) {
                Some(acc) => print!(
                    "{:>26}",
                    format!("{:.3} ({:.1} mm)", acc.pmd_e4(), acc.mm())
                ),
                None => print!("{:>26}", "-"),
            }
        }
        println!();
    }
    println!("edge-length distortion against the identity mesh (needs no ground truth)");
    let mut ed_rows = vec![(label, &model), ("ground truth", &truth)];
    if !a.no_density {
        ed_rows.push(("npt, identity 1:4 sides", &dens_id));
        ed_rows.push(("npt, pose 1:4 sides", &dens_pose));
        ed_rows.push(("npt, pose subdivided", &fine_pose));
    }
    for (name, m) in ed_rows {
        print!("{name:<24}");
        for s in sets {
            match m.get(s).and_then(Acc::edge_distortion) {
                Some(d) => print!("{:>26}", format!("{d:.4}")),
                None => print!("{:>26}", "-"),
            }
        }
        println!();
    }
    if dt_secs.2 > 0 {
        let n = dt_secs.2 as f64;
        println!(
            "deformation transfer: {:.1} ms factorization + {:.1} ms transfer per pair",
            dt_secs.0 / n * 1e3,
            dt_secs.1 / n * 1e3
        );
    }
    Ok(())
}
