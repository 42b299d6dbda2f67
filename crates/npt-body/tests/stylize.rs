//! Stylized proportions through the kit's skeleton (`Kit::stylized_posed`).

use std::path::PathBuf;

use npt_body::{Kit, PoseRef, PoseSet, Proportions};

fn kit() -> Kit {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/kit/anny_kit.safetensors");
    Kit::load(&path).expect("committed kit loads")
}

fn height(points: &[glam::Vec3]) -> f32 {
    let (lo, hi) = npt_mesh::bounds::bounds(points);
    hi.z - lo.z
}

#[test]
fn unit_proportions_are_the_kit_body_and_scales_change_the_parts_they_name() {
    let kit = kit();
    let id = kit.identity_set("test").expect("test set")[0];
    let pose = PoseRef::new(PoseSet::Seen, 2);
    let plain = kit.posed(id, pose).expect("posed");
    let same = kit
        .stylized_posed(id, &Proportions::default(), pose)
        .expect("stylized");
    let worst = plain
        .positions
        .iter()
        .zip(&same.positions)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0f32, f32::max);
    assert!(worst < 1e-5, "unit scales moved a vertex {worst} m");
    assert_eq!(same.triangles, plain.triangles);

    // In the rest-like `seen` poses the body stands: longer legs and a bigger head make it
    // taller, shorter legs shorter, by amounts of the parts' size.
    let rest_pose = PoseRef::new(PoseSet::Seen, 0);
    let h0 = height(&kit.posed(id, rest_pose).expect("posed").positions);
    let with = |p: Proportions| {
        height(
            &kit.stylized_posed(id, &p, rest_pose)
                .expect("stylized")
                .positions,
        )
    };
    let long_legs = with(Proportions {
        leg_length: 1.3,
        ..Proportions::default()
    });
    let short_legs = with(Proportions {
        leg_length: 0.7,
        ..Proportions::default()
    });
    let big_head = with(Proportions {
        head: 1.6,
        ..Proportions::default()
    });
    // Legs are about half the height, the head about an eighth.
    assert!(
        long_legs > h0 + 0.08 && long_legs < h0 + 0.4,
        "{h0} -> {long_legs}"
    );
    assert!(
        short_legs < h0 - 0.08 && short_legs > h0 - 0.4,
        "{h0} -> {short_legs}"
    );
    assert!(
        big_head > h0 + 0.05 && big_head < h0 + 0.25,
        "{h0} -> {big_head}"
    );
    // Girth: thicker arms leave the height alone.
    let thick = with(Proportions {
        arm_girth: 1.4,
        ..Proportions::default()
    });
    assert!((thick - h0).abs() < 0.01, "{h0} -> {thick}");
}
