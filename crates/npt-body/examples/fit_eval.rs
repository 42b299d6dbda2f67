//! Measures the fit route on the kit's benchmark pairs, with the true template order (kit meshes are
//! in template order) or that order moved by a smooth random field:
//! `cargo run --release -p npt-body --example fit_eval -- [--kit PATH] [--per-set N] [--k K]
//!  [--noise-cm X] [--parts] [--pair N] [--val N] [--samples S] [--pose-prior W] [--shape-prior W]
//!  [--iterations N] [--init-mass M] [--active-mass M] [--huber METRES]
//!  [--prior-residual METRES] [--learned-pose-prior W] [--model FILE]`.
//! Each pair: both meshes fitted, the identity re-skinned into the pose mesh's fitted pose, scored
//! against the ground truth as `npt eval` scores (PMD x1e-4, `npt_body::Score`). `--parts` splits
//! the error by body part, `--pair N` runs only the N-th pair of each set and lists its worst-fitted
//! bones, `--val N` measures N pairs of the `val` identities instead (the model then built without
//! them): the place to choose settings without looking at the benchmark. `--model FILE` fits a
//! body-model file (`npt_body::model::file`) instead of building the model from the kit.

use std::path::PathBuf;
use std::time::Instant;

use glam::Vec3;
use kiddo::immutable::float::kdtree::ImmutableKdTree;
use std::collections::BTreeMap;

use npt_body::{
    fit_body_rematched, reskin, BenchmarkSet, BodyModel, FitOptions, Kit, PoseRef, PoseSet, Score,
};

struct Args {
    kit: PathBuf,
    per_set: usize,
    k: usize,
    options: FitOptions,
    /// Pairs of `val` identities instead of the benchmark (model built without them).
    val: Option<usize>,
    noise_cm: f64,
    parts: bool,
    /// Re-matching rounds after each fit (`fit_body_rematched`).
    rematch: usize,
    /// Only this pair of each set (its index within the set), with per-bone diagnostics.
    only: Option<usize>,
    /// A body-model file to fit instead of a model built from the kit.
    model: Option<PathBuf>,
}

/// Per part: (share of PMD, RMS mm).
type PartErrors = [(f64, f64); 6];

/// Body parts by the label of a vertex's heaviest bone, for `--parts`.
const PARTS: [&str; 6] = ["head", "torso", "arms", "hands", "legs", "feet"];

fn part_of(label: &str) -> usize {
    let has = |k: &[&str]| k.iter().any(|s| label.starts_with(s));
    if has(&["neck", "head", "eye"]) {
        0
    } else if has(&["upperarm", "lowerarm"]) {
        2
    } else if has(&["wrist", "finger", "metacarpal"]) {
        3
    } else if has(&["upperleg", "lowerleg"]) {
        4
    } else if has(&["foot", "toe"]) {
        5
    } else {
        1
    }
}

/// Per part: (sum of squared differences after PMD's bounding-box centring / (3 V), i.e. the
/// part's share of PMD) and the part's RMS distance (mm) without centring.
fn part_errors(a: &[Vec3], b: &[Vec3], part: &[usize]) -> PartErrors {
    let n = a.len() as f64;
    let centre = |p: &[Vec3]| {
        let (lo, hi) = p
            .iter()
            .fold((Vec3::MAX, Vec3::MIN), |(l, h), v| (l.min(*v), h.max(*v)));
        ((lo + hi) * 0.5).as_dvec3()
    };
    let off = centre(a) - centre(b);
    let mut sq = [0.0; 6];
    let mut raw = [0.0; 6];
    let mut count = [0usize; 6];
    for ((x, y), &p) in a.iter().zip(b).zip(part) {
        let d = (*x - *y).as_dvec3();
        sq[p] += (d - off).length_squared();
        raw[p] += d.length_squared();
        count[p] += 1;
    }
    std::array::from_fn(|p| {
        (
            sq[p] / (3.0 * n),
            (raw[p] / count[p].max(1) as f64).sqrt() * 1e3,
        )
    })
}

fn parse() -> Result<Args, Box<dyn std::error::Error>> {
    let mut a = Args {
        kit: "assets/kit/anny_kit.safetensors".into(),
        per_set: 4,
        k: 20,
        options: FitOptions::default(),
        val: None,
        noise_cm: 0.0,
        parts: false,
        rematch: 0,
        only: None,
        model: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--kit" => a.kit = value()?.into(),
            "--per-set" => a.per_set = value()?.parse()?,
            "--k" => a.k = value()?.parse()?,
            "--samples" => a.options.samples = value()?.parse()?,
            "--val" => a.val = Some(value()?.parse()?),
            "--noise-cm" => a.noise_cm = value()?.parse()?,
            "--parts" => a.parts = true,
            "--rematch" => a.rematch = value()?.parse()?,
            "--pose-prior" => a.options.pose_prior = value()?.parse()?,
            "--shape-prior" => a.options.shape_prior = value()?.parse()?,
            "--iterations" => a.options.iterations = value()?.parse()?,
            "--init-mass" => a.options.init_mass = value()?.parse()?,
            "--active-mass" => a.options.active_mass = value()?.parse()?,
            "--huber" => a.options.huber = value()?.parse()?,
            "--prior-residual" => a.options.prior_residual = value()?.parse()?,
            "--learned-pose-prior" => a.options.learned_pose_prior = value()?.parse()?,
            "--pair" => a.only = Some(value()?.parse()?),
            "--model" => a.model = Some(value()?.into()),
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    Ok(a)
}

/// One transfer to measure: `identity` in `identity_pose` takes the pose of `pose_identity` in `pose`.
struct Case {
    set: &'static str,
    n: usize,
    identity: usize,
    identity_pose: PoseRef,
    pose_identity: usize,
    pose: PoseRef,
}

/// The benchmark's pairs (the first `per_set` of each set), or with `--val N` N pairs of the `val`
/// identities in `train_ext` poses: pair s is val[s % 8] in pose 2s onto val[(s + 1 + s / 8) % 8]
/// in pose 2s + 1 (the pairing of npt-deform's rotation_sweep).
fn cases(kit: &Kit, args: &Args) -> Result<Vec<Case>, Box<dyn std::error::Error>> {
    if let Some(count) = args.val {
        let val = kit.identity_set("val").ok_or("no val set")?;
        let m = val.len();
        return Ok((0..count)
            .map(|s| Case {
                set: "val",
                n: s,
                identity: val[s % m],
                identity_pose: PoseRef::new(PoseSet::TrainExt, 2 * s),
                pose_identity: val[(s + 1 + s / m) % m],
                pose: PoseRef::new(PoseSet::TrainExt, 2 * s + 1),
            })
            .collect());
    }
    let mut out = Vec::new();
    for set in BenchmarkSet::ALL {
        let pairs = kit.benchmark().iter().filter(|p| p.set == set);
        for (n, pair) in pairs.take(args.per_set).enumerate() {
            out.push(Case {
                set: set.as_str(),
                n,
                identity: pair.identity,
                identity_pose: pair.identity_pose,
                pose_identity: pair.pose_identity,
                pose: pair.pose,
            });
        }
    }
    Ok(out)
}

/// What one case measured: fit residuals (mm), seconds, and the per-part errors for `--parts`.
struct Row {
    set: &'static str,
    rms: (f64, f64),
    secs: f64,
    corr: (f64, f64),
    parts: Option<(PartErrors, PartErrors)>,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = parse()?;
    let kit = Kit::load(&args.kit)?;
    let t = Instant::now();
    let model = if let Some(file) = &args.model {
        BodyModel::from_safetensors(&std::fs::read(file)?)?
    } else if args.val.is_some() {
        // Settings are chosen on the val identities, so the model must not have seen them.
        let mut ids = kit.identity_set("train").ok_or("no train set")?.to_vec();
        ids.extend_from_slice(kit.identity_set("train_ext").ok_or("no train_ext set")?);
        BodyModel::build_from(&kit, ids, args.k)?
    } else {
        BodyModel::build(&kit, args.k)?
    };
    println!(
        "model: K = {}, {} training identities, built in {:.1} s; noise {} cm",
        model.shape_count(),
        model.identities().len(),
        t.elapsed().as_secs_f64(),
        args.noise_cm
    );
    println!("{:?}", args.options);
    let part: Vec<usize> = (0..kit.vertex_count())
        .map(|v| {
            let heaviest = model
                .influences(v)
                .fold((0, -1.0), |m, (b, w)| if w > m.1 { (b, w) } else { m });
            part_of(&kit.bone_labels()[heaviest.0])
        })
        .collect();
    let mut scores: BTreeMap<&str, Score> = BTreeMap::new();
    let mut gt_edge: BTreeMap<&str, Score> = BTreeMap::new();
    let mut rows: Vec<Row> = Vec::new();
    let mut order: Vec<&str> = Vec::new();
    println!(
        "pair set identity pose_identity | PMD x1e-4 | fit RMS mm identity / pose | iterations | s"
    );
    for case in cases(&kit, &args)? {
        if args.only.is_some_and(|k| k != case.n) {
            continue;
        }
        if !order.contains(&case.set) {
            order.push(case.set);
        }
        let identity = kit.posed(case.identity, case.identity_pose)?.positions;
        let pose = kit.posed(case.pose_identity, case.pose)?.positions;
        let truth = kit.posed(case.identity, case.pose)?.positions;
        let t = Instant::now();
        let seed = case.n as u64;
        let ci = correspondence(&identity, kit.triangles(), args.noise_cm, 11 + seed);
        let cp = correspondence(&pose, kit.triangles(), args.noise_cm, 7 + seed);
        let (fi, ci) = fit_body_rematched(&model, &identity, &ci, &args.options, args.rematch)?;
        let (fp, cp) = fit_body_rematched(&model, &pose, &cp, &args.options, args.rematch)?;
        let out = reskin(&model, &identity, &ci, &fi, &fp)?;
        // How far (mm) each point's template vertex lies from its true one, on the mesh itself.
        let corr_mm = |c: &[u32], p: &[Vec3]| {
            c.iter()
                .enumerate()
                .map(|(i, &v)| f64::from(p[v as usize].distance(p[i])))
                .sum::<f64>()
                / c.len() as f64
                * 1e3
        };
        let corr_err = (corr_mm(&ci, &identity), corr_mm(&cp, &pose));
        let secs = t.elapsed().as_secs_f64();
        let score = scores.entry(case.set).or_default();
        score.add(&out, &truth)?;
        score.add_edge(kit.triangles(), &out, &identity);
        // The ground truth's own distortion against the identity: what the pose change itself costs.
        gt_edge
            .entry(case.set)
            .or_default()
            .add_edge(kit.triangles(), &truth, &identity);
        let pmd = npt_geom::metrics::pmd(&out, &truth).unwrap_or(f64::NAN) * 1e4;
        println!(
            "{} {} {} {} | {pmd:.3} | {:.2} / {:.2} | {} / {} | {secs:.2} | {:.1} / {:.1}",
            case.n,
            case.set,
            case.identity,
            case.pose_identity,
            fi.rms * 1e3,
            fp.rms * 1e3,
            fi.iterations,
            fp.iterations,
            corr_err.0,
            corr_err.1
        );
        if args.only.is_some() {
            worst_bones(&kit, &model, "identity", &fi, case.identity_pose, &ci)?;
            worst_bones(&kit, &model, "pose", &fp, case.pose, &cp)?;
        }
        let parts = if args.parts {
            let fitted = npt_body::fit::model_points(&model, &fp)?;
            Some((
                part_errors(&out, &truth, &part),
                part_errors(&fitted, &pose, &part),
            ))
        } else {
            None
        };
        rows.push(Row {
            set: case.set,
            rms: (fi.rms * 1e3, fp.rms * 1e3),
            secs,
            corr: corr_err,
            parts,
        });
    }
    println!("\n| set | pairs | PMD x1e-4 | mean vertex mm | edge distortion (ground truth's) | fit RMS mm (identity / pose) | s per pair | correspondence error mm (identity / pose) |");
    println!("|---|---|---|---|---|---|---|---|");
    for set in &order {
        let s = &scores[set];
        let mine: Vec<&Row> = rows.iter().filter(|r| r.set == *set).collect();
        let mean = |f: &dyn Fn(&Row) -> f64| {
            mine.iter().map(|r| f(r)).sum::<f64>() / mine.len().max(1) as f64
        };
        println!(
            "| {set} | {} | {:.3} | {:.2} | {:.4} ({:.4}) | {:.2} / {:.2} | {:.2} | {:.1} / {:.1} |",
            s.scored(),
            s.pmd_e4().unwrap_or(f64::NAN),
            s.mm().unwrap_or(f64::NAN),
            s.edge_distortion().unwrap_or(f64::NAN),
            gt_edge[set].edge_distortion().unwrap_or(f64::NAN),
            mean(&|r| r.rms.0),
            mean(&|r| r.rms.1),
            mean(&|r| r.secs),
            mean(&|r| r.corr.0),
            mean(&|r| r.corr.1)
        );
    }
    if args.parts {
        print_parts(&rows, &order, &part);
    }
    Ok(())
}

/// The bones whose fitted local rotation is furthest from the truth, with their skin mass.
fn worst_bones(
    kit: &Kit,
    model: &BodyModel,
    name: &str,
    fit: &npt_body::BodyFit,
    pose: npt_body::PoseRef,
    corr: &[u32],
) -> Result<(), Box<dyn std::error::Error>> {
    let (truth, _) = kit.pose_parameters(pose)?;
    let mut mass = vec![0.0; model.bone_count()];
    for &r in corr {
        for (b, w) in model.influences(r as usize) {
            mass[b] += w;
        }
    }
    let mut errs: Vec<(f64, usize)> = (0..model.bone_count())
        .map(|b| {
            let m = fit.rotations[b].transpose() * npt_body::rotvec_to_matrix(truth[b]);
            let c = (m.x_axis.x + m.y_axis.y + m.z_axis.z - 1.0) / 2.0;
            (c.clamp(-1.0, 1.0).acos().to_degrees(), b)
        })
        .collect();
    errs.sort_by(|a, b| b.0.total_cmp(&a.0));
    let list: Vec<String> = errs
        .iter()
        .take(8)
        .map(|(e, b)| {
            format!(
                "{} {e:.1} deg (mass {:.0})",
                kit.bone_labels()[*b],
                mass[*b]
            )
        })
        .collect();
    println!("  {name} fit, worst local rotations: {}", list.join(", "));
    Ok(())
}

fn print_parts(rows: &[Row], order: &[&str], part: &[usize]) {
    println!("\nPer body part (a vertex's part is its heaviest bone's): share of the result's PMD x1e-4 | pose fit's RMS mm over all the part's vertices");
    println!(
        "| set | {} |",
        PARTS
            .map(|p| format!(
                "{p} ({} v)",
                part.iter().filter(|&&q| PARTS[q] == p).count()
            ))
            .join(" | ")
    );
    println!("|---|{}", "---|".repeat(PARTS.len()));
    for set in order {
        let mine: Vec<_> = rows
            .iter()
            .filter(|r| r.set == *set)
            .filter_map(|r| r.parts)
            .collect();
        if mine.is_empty() {
            continue;
        }
        let n = mine.len() as f64;
        let cells: Vec<String> = (0..PARTS.len())
            .map(|p| {
                let share = mine.iter().map(|r| r.0[p].0).sum::<f64>() / n * 1e4;
                let fit = mine.iter().map(|r| r.1[p].1).sum::<f64>() / n;
                format!("{share:.3} \\| {fit:.1}")
            })
            .collect();
        println!("| {set} | {} |", cells.join(" | "));
    }
}

/// The template vertex of each point: the true order, or (noise > 0) the vertex nearest to the point
/// moved by a smooth random field of that RMS.
fn correspondence(points: &[Vec3], triangles: &[[u32; 3]], noise_cm: f64, seed: u64) -> Vec<u32> {
    if noise_cm <= 0.0 {
        return (0..points.len() as u32).collect();
    }
    let field = smooth_field(points.len(), triangles, noise_cm / 100.0, seed);
    let pts: Vec<[f32; 3]> = points.iter().map(|p| p.to_array()).collect();
    let tree: ImmutableKdTree<f32, u32, 3, 32> = ImmutableKdTree::new_from_slice(&pts);
    points
        .iter()
        .zip(&field)
        .map(|(p, f)| {
            tree.nearest_one::<kiddo::SquaredEuclidean>(&(*p + *f).to_array())
                .item
        })
        .collect()
}

/// White noise smoothed by 60 steps of neighbour averaging, centred and scaled to `rms` metres (the
/// numpy spike's field).
fn smooth_field(n: usize, triangles: &[[u32; 3]], rms: f64, seed: u64) -> Vec<Vec3> {
    let mut neighbours = vec![Vec::new(); n];
    for t in triangles {
        for k in 0..3 {
            let (a, b) = (t[k] as usize, t[(k + 1) % 3] as usize);
            neighbours[a].push(b);
            neighbours[b].push(a);
        }
    }
    for list in &mut neighbours {
        list.sort_unstable();
        list.dedup();
    }
    let mut state = seed;
    let mut uniform = || {
        state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut gauss = || {
        let (u, v) = (uniform().max(1e-300), uniform());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    };
    let mut x: Vec<[f64; 3]> = (0..n).map(|_| [gauss(), gauss(), gauss()]).collect();
    for _ in 0..60 {
        x = neighbours
            .iter()
            .map(|list| {
                let mut s = [0.0; 3];
                for &j in list {
                    for a in 0..3 {
                        s[a] += x[j][a];
                    }
                }
                let d = list.len().max(1) as f64;
                [s[0] / d, s[1] / d, s[2] / d]
            })
            .collect();
    }
    let mut mean = [0.0; 3];
    for p in &x {
        for a in 0..3 {
            mean[a] += p[a] / n as f64;
        }
    }
    let ms: f64 = x
        .iter()
        .map(|p| (0..3).map(|a| (p[a] - mean[a]).powi(2)).sum::<f64>())
        .sum::<f64>()
        / n as f64;
    let scale = rms / ms.sqrt().max(1e-300);
    x.iter()
        .map(|p| {
            Vec3::new(
                ((p[0] - mean[0]) * scale) as f32,
                ((p[1] - mean[1]) * scale) as f32,
                ((p[2] - mean[2]) * scale) as f32,
            )
        })
        .collect()
}
