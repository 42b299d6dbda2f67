//! `--correspondence`: bodies of the kit's template go by the body model's fit (both meshes fitted,
//! the identity re-skinned), other bodies of one template by vertex order (rotation transfer of
//! the identity's surface), meshes that share nothing by the fit from the correspondence
//! network's coordinates, or through the network where that fit stays far.

mod common;
use common::{kit_pose, ok, root, text, tmpdir, transfer};
use glam::{Quat, Vec3};
use npt_geom::metrics::{mean_vertex_distance, pmd};
use npt_mesh::{load_mesh, save_mesh};

#[test]
fn kit_bodies_go_by_the_fit_and_bodies_of_one_template_by_vertex_order_both_beating_the_network() {
    let tmp = tmpdir("corr-order");
    let dir = tmp.path();
    let (pose, identity, truth) = (
        dir.join("pose.obj"),
        dir.join("identity.obj"),
        dir.join("truth.obj"),
    );
    kit_pose(30, "unseen:5", &pose);
    kit_pose(31, "seen:9", &identity);
    kit_pose(31, "unseen:5", &truth);
    let by_fit = dir.join("fit.obj");
    let report = ok(transfer(&pose, &identity, &by_fit, &[]));
    assert!(report.contains("body model fitted"), "{report}");
    assert!(
        report.contains("fit from template order, residual"),
        "{report}"
    );
    let forced = ok(transfer(
        &pose,
        &identity,
        &dir.join("fit2.obj"),
        &["--correspondence", "fit"],
    ));
    assert!(forced.contains("body model fitted"), "{forced}");
    let by_order = dir.join("order.obj");
    let forced = ok(transfer(
        &pose,
        &identity,
        &by_order,
        &["--correspondence", "index"],
    ));
    assert!(
        forced.contains("vertex order (shared topology)"),
        "{forced}"
    );
    let network = dir.join("network.obj");
    let report = ok(transfer(
        &pose,
        &identity,
        &network,
        &["--correspondence", "none"],
    ));
    assert!(report.contains("network (no correspondence)"), "{report}");
    let gt = load_mesh(&truth).unwrap().positions;
    let e_fit = pmd(&load_mesh(&by_fit).unwrap().positions, &gt).unwrap();
    let e_order = pmd(&load_mesh(&by_order).unwrap().positions, &gt).unwrap();
    let e_net = pmd(&load_mesh(&network).unwrap().positions, &gt).unwrap();
    // The benchmark in template order: fit 0.07-0.12 x1e-4, vertex order 5.8-7.8 (docs/FIT.md).
    assert!(e_fit < 1e-4, "fit PMD {e_fit:.3e}");
    assert!(
        e_fit * 5.0 < e_order,
        "fit {e_fit:.3e}, vertex order {e_order:.3e}"
    );
    // A prototype measured 6.0 vs 22.3 (PMD x1e-4, five kit pairs): at least twice as good.
    assert!(
        e_order * 2.0 < e_net,
        "vertex order PMD {e_order:.3e}, network {e_net:.3e}"
    );
}

#[test]
fn a_turned_pose_of_the_same_template_gives_the_same_result() {
    let tmp = tmpdir("corr-turned");
    let dir = tmp.path();
    let (pose, identity) = (dir.join("pose.obj"), dir.join("identity.obj"));
    kit_pose(20, "wide_unseen:7", &pose);
    kit_pose(21, "seen:3", &identity);
    let base = dir.join("base.obj");
    ok(transfer(&pose, &identity, &base, &[]));
    let base = load_mesh(&base).unwrap().positions;
    let mut m = load_mesh(&pose).unwrap();
    let q = Quat::from_axis_angle(Vec3::Z, 90f32.to_radians());
    for p in &mut m.positions {
        *p = ((q * *p) * 1e6).round() / 1e6;
    }
    let turned = dir.join("turned.obj");
    save_mesh(&m, &turned).unwrap();
    let out = dir.join("out.obj");
    let report = ok(transfer(&turned, &identity, &out, &[]));
    assert!(report.contains("pose +x"), "{report}");
    let d = mean_vertex_distance(&load_mesh(&out).unwrap().positions, &base).unwrap();
    assert!(d < 1e-4, "{d} m from the unturned pose's result ({report})");
}

#[test]
fn index_correspondence_needs_a_shared_topology() {
    let tmp = tmpdir("corr-index");
    let dir = tmp.path();
    let r = root();
    let o = transfer(
        &r.join("assets/samples/pose.obj"),
        &r.join("assets/samples/identity_remeshed.obj"),
        &dir.join("out.obj"),
        &["--correspondence", "index"],
    );
    assert!(!o.status.success());
    let msg = text(&o);
    assert!(
        msg.contains("6177 vertices") && msg.contains("13718"),
        "the error names both counts: {msg}"
    );
    assert!(!dir.join("out.obj").exists());
    // The fit takes any body: the remeshed sample starts from the correspondence network's
    // canonical coordinates, and auto takes that route too.
    let forced = ok(transfer(
        &r.join("assets/samples/pose.obj"),
        &r.join("assets/samples/identity_remeshed.obj"),
        &dir.join("fit.obj"),
        &["--correspondence", "fit"],
    ));
    assert!(forced.contains("body model fitted"), "{forced}");
    assert!(forced.contains("canonical coordinates"), "{forced}");
    let report = ok(transfer(
        &r.join("assets/samples/pose.obj"),
        &r.join("assets/samples/identity_remeshed.obj"),
        &dir.join("auto.obj"),
        &["--facing", "+z"],
    ));
    assert!(report.contains("body model fitted"), "{report}");
    // The same body in the template's topology gives (nearly) the same surface: the remeshed
    // result lies within 1 cm on average of the template-order result (measured: 4.4 mm mean
    // nearest-vertex distance one way; the network's result: 4.9 cm).
    let template = ok(transfer(
        &r.join("assets/samples/pose.obj"),
        &r.join("assets/samples/identity.obj"),
        &dir.join("template.obj"),
        &["--facing", "+z"],
    ));
    assert!(template.contains("template order"), "{template}");
    let gap = npt_geom::metrics::surface_fit(
        &load_mesh(&dir.join("auto.obj")).unwrap().positions,
        &load_mesh(&dir.join("template.obj")).unwrap().positions,
    )
    .unwrap();
    assert!(gap < 0.01, "{gap} m from the template-order result");
    // A stylized body (head x1.6, short legs) lies outside the shape space: its fit stays far,
    // and the network takes over with a note that says so.
    let report = ok(transfer(
        &r.join("assets/samples/pose.obj"),
        &r.join("assets/samples/identity_stylized.obj"),
        &dir.join("stylized.obj"),
        &["--facing", "+z"],
    ));
    assert!(report.contains("network (no correspondence)"), "{report}");
    assert!(report.contains("the network used instead"), "{report}");
    let bad = transfer(
        &r.join("assets/samples/pose.obj"),
        &r.join("assets/samples/identity.obj"),
        &dir.join("x.obj"),
        &["--correspondence", "order"],
    );
    assert!(!bad.status.success());
    assert!(
        text(&bad).contains("not auto, index, learned, best, fit or none"),
        "{}",
        text(&bad)
    );
}

#[test]
fn learned_correspondence_places_a_body_that_shares_nothing() {
    let tmp = tmpdir("corr-learned");
    let dir = tmp.path();
    let r = root();
    let (pose, identity) = (
        r.join("assets/samples/pose.obj"),
        r.join("assets/samples/identity_remeshed.obj"),
    );
    let out = dir.join("learned.obj");
    let report = ok(transfer(
        &pose,
        &identity,
        &out,
        &["--correspondence", "learned", "--facing", "+z"],
    ));
    assert!(
        report.contains("learned (correspondence network)"),
        "{report}"
    );
    assert!(
        report.contains("correspondence network") && report.contains("npt-corr.safetensors"),
        "the report names the correspondence network: {report}"
    );
    // The result is the remeshed identity in the pose: closer to the network's own result than
    // the identity's rest shape is (the two routes agree on where the body goes).
    let network = dir.join("network.obj");
    ok(transfer(&pose, &identity, &network, &["--facing", "+z"]));
    let rest = load_mesh(&identity).unwrap().positions;
    let learned = load_mesh(&out).unwrap();
    assert_eq!(learned.positions.len(), rest.len());
    let net = load_mesh(&network).unwrap().positions;
    let apart = mean_vertex_distance(&learned.positions, &net).unwrap();
    let moved = mean_vertex_distance(&rest, &net).unwrap();
    assert!(
        apart < 0.5 * moved,
        "learned result {apart} m from the network's, the rest shape {moved} m"
    );
    // Bad correspondence weights: an error naming the file, nothing written.
    for (file, needle) in [
        (dir.join("missing.safetensors"), "missing.safetensors"),
        (
            r.join("assets/weights/npt-tiny-maxpool.safetensors"),
            "pose-transfer (NPT) network",
        ),
    ] {
        let o = transfer(
            &pose,
            &identity,
            &dir.join("bad.obj"),
            &[
                "--correspondence",
                "learned",
                "--facing",
                "+z",
                "--corr-weights",
                file.to_str().unwrap(),
            ],
        );
        assert!(!o.status.success());
        assert!(text(&o).contains(needle), "{}", text(&o));
        assert!(!dir.join("bad.obj").exists());
    }
}

#[test]
fn best_fit_leaves_the_network_only_for_a_clearly_closer_learned_result() {
    let tmp = tmpdir("corr-best");
    let dir = tmp.path();
    let r = root();
    let (pose, identity) = (
        r.join("assets/samples/pose.obj"),
        r.join("assets/samples/identity_remeshed.obj"),
    );
    let out = dir.join("best.obj");
    let report = ok(transfer(
        &pose,
        &identity,
        &out,
        &["--correspondence", "best", "--facing", "+z"],
    ));
    // "(distance to the pose mesh: network 72.3 mm, learned 71.0 mm, learned from network 70.2 mm)"
    let list = report
        .split("distance to the pose mesh: ")
        .nth(1)
        .and_then(|s| s.split(')').next())
        .unwrap_or_else(|| panic!("no candidate list: {report}"));
    let fits: Vec<(String, f64)> = list
        .split(", ")
        .map(|c| {
            let (name, mm) = c
                .rsplit_once(' ')
                .and_then(|(n, _)| n.rsplit_once(' '))
                .unwrap();
            (name.to_string(), mm.parse().unwrap())
        })
        .collect();
    assert_eq!(fits.len(), 3, "{list}");
    assert_eq!(
        fits.iter().map(|f| f.0.as_str()).collect::<Vec<_>>(),
        ["network", "learned", "learned from network"]
    );
    // npt_runtime::pipeline::BEST_FIT_MARGIN: the network unless 1.3x further than the closer.
    let closer = if fits[2].1 < fits[1].1 {
        &fits[2]
    } else {
        &fits[1]
    };
    let best = if fits[0].1 > 1.3 * closer.1 {
        closer
    } else {
        &fits[0]
    };
    let (flag, described) = match best.0.as_str() {
        "network" => (Some("none"), "network (no correspondence)"),
        "learned" => (
            Some("learned"),
            "learned (correspondence network), rotation",
        ),
        _ => (None, "re-matched from the network's result"),
    };
    assert!(
        report.contains(described),
        "{best:?} is the closest: {report}"
    );
    let result = load_mesh(&out).unwrap().positions;
    assert_eq!(result.len(), load_mesh(&identity).unwrap().positions.len());
    // The chosen route's own output, byte for byte.
    if let Some(flag) = flag {
        let alone = dir.join("alone.obj");
        ok(transfer(
            &pose,
            &identity,
            &alone,
            &["--correspondence", flag, "--facing", "+z"],
        ));
        assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&alone).unwrap());
    }
}
