//! The re-skinned identity as a skeleton (`BodyRig`): linear blend skinning of its bind pose by
//! the joints' frames is `reskin` (so a skinned file replays the fit route), and the identity's
//! own fit gives the identity back.

use std::path::PathBuf;

use npt_body::{fit_body, reskin, BodyModel, BodyRig, FitOptions, Kit};

fn max_distance(a: &[glam::Vec3], b: &[glam::Vec3]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| x.distance(*y))
        .fold(0.0, f32::max)
}

#[test]
fn skinning_the_bind_pose_by_the_joint_frames_is_reskinning() {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/kit/anny_kit.safetensors");
    let kit = Kit::load(&path).expect("kit");
    let model = BodyModel::build(&kit, 10).expect("model");
    let pair = kit.benchmark()[3];
    let meshes = kit.pair_meshes(&pair).expect("pair");
    let corr: Vec<u32> = (0..kit.vertex_count() as u32).collect();
    let options = FitOptions {
        iterations: 20,
        ..FitOptions::default()
    };
    let fi = fit_body(&model, &meshes.identity.positions, &corr, &options).expect("identity fit");
    let fp = fit_body(&model, &meshes.pose.positions, &corr, &options).expect("pose fit");
    let rig = BodyRig::new(&model, &meshes.identity.positions, &corr, &fi).expect("rig");
    let want = reskin(&model, &meshes.identity.positions, &corr, &fi, &fp).expect("reskin");
    let got = rig.skin(
        &rig.joint_frames(&model, &fp).expect("frames"),
        rig.influences(),
    );
    let d = max_distance(&got, &want);
    assert!(d < 1e-5, "LBS of the rig is {d} m from reskin");
    // The identity's own fit poses the bind pose back into the identity.
    let back = rig.skin(
        &rig.joint_frames(&model, &fi).expect("frames"),
        rig.influences(),
    );
    let d = max_distance(&back, &meshes.identity.positions);
    assert!(d < 1e-5, "the identity's own pose is {d} m off");
    // The bind pose is a rest pose, not the identity: the fit moved it.
    assert!(max_distance(rig.rest(), &meshes.identity.positions) > 0.01);
    assert_eq!(rig.heads().len(), model.bone_count());
    // A fit of another model's size is refused.
    let mut short = fp.clone();
    short.rotations.pop();
    assert!(rig.joint_frames(&model, &short).is_err());
    assert!(BodyRig::new(&model, &meshes.identity.positions, &corr[1..], &fi).is_err());
}
