//! Prints benchmark pairs as `npt kit pose` arguments: `IDENTITY POSE_REF POSE_IDENTITY POSE_REF`
//! per manifest index given (all when none), to reproduce one pair with the CLI.
//!
//!     cargo run --release -p npt-cli --example benchmark_pairs -- [INDEX ...]

use npt_body::Kit;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let kit = Kit::load(std::path::Path::new("assets/kit/anny_kit.safetensors"))?;
    let wanted: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|s| s.parse().ok())
        .collect();
    for (k, p) in kit.benchmark().iter().enumerate() {
        if wanted.is_empty() || wanted.contains(&k) {
            println!(
                "{k} {} {} {}:{} {} {}:{}",
                p.set.as_str(),
                p.identity,
                p.identity_pose.set.as_str(),
                p.identity_pose.index,
                p.pose_identity,
                p.pose.set.as_str(),
                p.pose.index
            );
        }
    }
    Ok(())
}
