//! Chooses the body model's number of shape components by held-out reconstruction:
//! `cargo run --release -p npt-body --example shape_space -- [--kit PATH] [--k 6,10,16,20,30]`.
//! For each K: the RMS distance (mm) of every `test` identity's rest shape from its projection onto
//! the shape space, and the error of the regressed skeleton (heads in mm, orientations in degrees)
//! against the identity's own, with the coefficients of that projection.

use std::path::PathBuf;
use std::time::Instant;

use npt_body::{BodyModel, Kit};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut kit_path = PathBuf::from("assets/kit/anny_kit.safetensors");
    let mut ks = vec![6, 10, 16, 20, 30];
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--kit" => kit_path = args.next().ok_or("--kit needs a path")?.into(),
            "--k" => {
                ks = args
                    .next()
                    .ok_or("--k needs a list")?
                    .split(',')
                    .map(str::parse)
                    .collect::<Result<_, _>>()?
            }
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    let kit = Kit::load(&kit_path)?;
    let test = kit.identity_set("test").ok_or("no test set")?.to_vec();
    println!("| K | rest RMS mm (mean / max over {} test identities) | heads mm (mean / max) | orientations deg (mean / max) | build s |", test.len());
    println!("|---|---|---|---|---|");
    for &k in &ks {
        let t = Instant::now();
        let model = BodyModel::build(&kit, k)?;
        let build = t.elapsed().as_secs_f64();
        let (mut rms, mut heads, mut angles) = (Vec::new(), Vec::new(), Vec::new());
        for &i in &test {
            let rest = kit.rest(i)?.positions;
            let beta = model.project(&rest);
            let recon = model.rest_shape(&beta);
            let sq: f64 = recon
                .iter()
                .zip(&rest)
                .map(|(a, b)| f64::from(a.distance_squared(*b)))
                .sum();
            rms.push((sq / rest.len() as f64).sqrt() * 1e3);
            let (true_rots, true_heads) = kit.rest_bones(i)?;
            let (rots, hs) = model.rest_bones(&beta);
            for (a, b) in hs.iter().zip(&true_heads) {
                heads.push(a.distance(*b) * 1e3);
            }
            for (a, b) in rots.iter().zip(&true_rots) {
                let m = a.transpose() * *b;
                let c = (m.x_axis.x + m.y_axis.y + m.z_axis.z - 1.0) / 2.0;
                angles.push(c.clamp(-1.0, 1.0).acos().to_degrees());
            }
        }
        let stats = |v: &[f64]| {
            (
                v.iter().sum::<f64>() / v.len().max(1) as f64,
                v.iter().copied().fold(0.0, f64::max),
            )
        };
        let (r, rm) = stats(&rms);
        let (h, hm) = stats(&heads);
        let (o, om) = stats(&angles);
        println!("| {k} | {r:.2} / {rm:.2} | {h:.2} / {hm:.2} | {o:.2} / {om:.2} | {build:.1} |");
    }
    Ok(())
}
