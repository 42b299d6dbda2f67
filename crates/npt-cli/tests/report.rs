//! `npt transfer --report FILE` and the `report` of `npt batch`'s items: their contents checked
//! against what the transfer did (the written files measured again, the report line, the
//! route), and every field they hold checked to be documented in docs/REPORTS.md.

mod common;

use common::{npt, npt_command, ok, root, text, tmpdir};
use npt_mesh::load_mesh;
use serde_json::Value;
use std::path::Path;

fn read_json(path: &Path) -> Value {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_slice(&bytes).unwrap()
}

/// `npt transfer --pose POSE --identity IDENTITY -o OUT --report REPORT EXTRA...`, its stdout.
fn transfer(pose: &str, identity: &str, out: &Path, report: &Path, extra: &[&str]) -> String {
    let o = npt_command()
        .args(["transfer", "--pose", pose, "--identity", identity, "-o"])
        .arg(out)
        .arg("--report")
        .arg(report)
        .args(extra)
        .output()
        .unwrap();
    ok(o)
}

/// The number after `label` in `line`.
fn figure(line: &str, label: &str) -> Option<f64> {
    let tail = line.split(label).nth(1)?;
    tail.split(|c: char| !(c.is_ascii_digit() || c == '.'))
        .next()?
        .parse()
        .ok()
}

fn finite(v: &Value, what: &str) -> f64 {
    let x = v
        .as_f64()
        .unwrap_or_else(|| panic!("{what} is not a number: {v}"));
    assert!(x.is_finite() && x >= 0.0, "{what} = {x}");
    x
}

/// The README's first job: the network route onto another mesh, refined. The report's figures
/// are the written file's (measured again here) and the raw network's, as the report line says.
#[test]
fn the_report_of_a_network_transfer_says_what_was_written() {
    let tmp = tmpdir("report-network");
    let out = tmp.path().join("result.obj");
    let path = tmp.path().join("deep/report.json");
    let identity = "assets/samples/identity_remeshed.obj";
    // The remeshed sample would take the fit by default: the network route is asked for.
    let stdout = transfer(
        "assets/samples/pose.obj",
        identity,
        &out,
        &path,
        &["--correspondence", "none"],
    );
    let r = read_json(&path);
    assert_eq!(r["npt_report"], 1);
    assert_eq!(r["command"], "transfer");
    assert_eq!(r["status"], "ok");
    assert_eq!(r["error"], Value::Null);
    assert_eq!(r["npt_version"], env!("CARGO_PKG_VERSION"));
    let id = load_mesh(&root().join(identity)).unwrap();
    assert_eq!(r["identity"]["path"], identity);
    assert_eq!(r["identity"]["vertices"], id.vertex_count());
    assert_eq!(r["identity"]["triangles"], id.triangles.len());
    assert!(r["backend"].as_str().unwrap().starts_with("cpu"));
    assert!(r["model"].as_str().unwrap().contains("npt-mid-maxpool"));
    let t = &r["transfer"];
    assert_eq!(t["pose"], "assets/samples/pose.obj");
    assert_eq!(t["pose_vertices"], 13718);
    assert_eq!(t["frames"], 1);
    assert_eq!(t["outputs"], serde_json::json!([out.to_str().unwrap()]));
    assert_eq!(t["output_bytes"], std::fs::metadata(&out).unwrap().len());
    assert_eq!(t["route"]["name"], "network");
    assert!(stdout.contains(&format!(
        "correspondence: {}",
        t["route"]["description"].as_str().unwrap()
    )));
    assert_eq!(
        (&t["facing"]["identity"], &t["facing"]["pose"]),
        (&"+z".into(), &"+z".into())
    );
    assert_eq!(t["fit"], Value::Null);
    let ed = &t["edge_distortion"];
    let written = load_mesh(&out).unwrap();
    let measured =
        npt_geom::metrics::edge_distortion(&id.triangles, &written.positions, &id.positions)
            .unwrap();
    let result = finite(&ed["result"], "result");
    assert!((result - measured).abs() < 1e-6, "{result} vs {measured}");
    assert_eq!(ed["result_max"], ed["result"]);
    let raw = finite(&ed["raw_network"], "raw_network");
    assert!(
        raw > 3.0 * result,
        "refinement: raw {raw}, written {result}"
    );
    assert_eq!(ed["plausibility"], ed["raw_network"]);
    assert_eq!(
        ed["implausible"],
        raw > ed["warning_above"].as_f64().unwrap()
    );
    // The report line: the written figure, the raw one labelled.
    let line_result = figure(&stdout, "edge distortion ").unwrap();
    let line_raw = figure(&stdout, "(raw network ").unwrap();
    assert!((line_result - result).abs() <= 5e-4 + 1e-9, "{stdout}");
    assert!((line_raw - raw).abs() <= 5e-4 + 1e-9, "{stdout}");
    for stage in ["facing", "network", "correspondence", "solve", "write"] {
        finite(&t["timings_s"][stage], stage);
    }
    assert!(t["timings_s"]["network"].as_f64().unwrap() > 0.0);
    let total = finite(&r["timings_s"]["total"], "total");
    let read = finite(&r["timings_s"]["read_pose"], "read_pose");
    let open = finite(&r["timings_s"]["open"], "open");
    assert!(read + open <= total);
    assert_eq!(t["warnings"], serde_json::json!([]));
    // Nothing else is left beside it (written through a temporary sibling, then renamed).
    let left: Vec<_> = std::fs::read_dir(path.parent().unwrap())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left, ["report.json"]);
}

#[test]
fn unrefined_fitted_and_failed_transfers_are_reported_as_they_went() {
    let tmp = tmpdir("report-routes");
    let dir = tmp.path();
    // --no-refine: the written result is the raw one, a single figure.
    let out = dir.join("raw.obj");
    let path = dir.join("raw.json");
    let stdout = transfer(
        "assets/samples/pose.obj",
        "assets/samples/identity_remeshed.obj",
        &out,
        &path,
        &["--no-refine", "--correspondence", "none"],
    );
    let ed = &read_json(&path)["transfer"]["edge_distortion"];
    assert_eq!(ed["raw_network"], Value::Null);
    assert_eq!(ed["plausibility"], ed["result"]);
    assert!(!stdout.contains("raw network"), "{stdout}");
    // Two bodies of the kit's template: the body model's fit, its residuals reported.
    let path = dir.join("fit.json");
    transfer(
        "assets/samples/pose.obj",
        "assets/samples/identity.obj",
        &dir.join("fit.glb"),
        &path,
        &["--correspondence", "fit"],
    );
    let t = &read_json(&path)["transfer"];
    assert_eq!(t["route"]["name"], "fit");
    let fit = &t["fit"];
    assert_eq!(fit["used"], true);
    let trusted = finite(&fit["trusted_below_m"], "trusted_below_m");
    assert!(finite(&fit["identity_residual_m"], "identity residual") < trusted);
    assert!(finite(&fit["pose_residual_m"], "pose residual") < trusted);
    assert_eq!(t["edge_distortion"]["raw_network"], Value::Null);
    finite(&t["edge_distortion"]["result"], "result");
    // A failure is reported too, with npt's error, and the exit status stays 1.
    let path = dir.join("failed.json");
    let o = npt_command()
        .args(["transfer", "--pose", "missing.obj", "--identity"])
        .arg("assets/samples/identity.obj")
        .arg("-o")
        .arg(dir.join("never.obj"))
        .arg("--report")
        .arg(&path)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let r = read_json(&path);
    assert_eq!(r["status"], "failed");
    let error = r["error"].as_str().unwrap();
    assert!(String::from_utf8_lossy(&o.stderr).contains(&format!("error: {error}")));
    assert_eq!(r["transfer"], Value::Null);
    assert_eq!(r["identity"]["vertices"], Value::Null);
    assert!(!dir.join("never.obj").exists());
}

/// `npt batch`'s summary holds the same report object per finished item, matching what
/// `npt transfer --report` says of the same transfer.
#[test]
fn batch_items_carry_the_transfer_report() {
    let tmp = tmpdir("report-batch");
    let dir = tmp.path();
    let poses = dir.join("poses");
    std::fs::create_dir_all(&poses).unwrap();
    std::fs::copy(root().join("assets/samples/pose.obj"), poses.join("p.obj")).unwrap();
    let out = dir.join("out");
    let identity = "assets/samples/identity_remeshed.obj";
    let o = npt_command()
        .args(["batch", "--identity", identity, "--poses"])
        .arg(&poses)
        .arg("-o")
        .arg(&out)
        .args(["--format", "obj", "--correspondence", "none"])
        .output()
        .unwrap();
    ok(o);
    let s = read_json(&out.join("npt-batch-summary.json"));
    assert_eq!(s["report_version"], 1);
    let item = &s["items"][0];
    let r = &item["report"];
    assert_eq!(r["pose"], item["input"]);
    assert_eq!(r["outputs"], item["outputs"]);
    assert_eq!(r["output_bytes"], item["bytes"]);
    assert_eq!(r["route"]["description"], item["correspondence"]);
    assert_eq!(r["edge_distortion"]["result"], item["edge_distortion"]);
    assert_eq!(
        r["edge_distortion"]["raw_network"],
        item["raw_edge_distortion"]
    );
    assert_eq!(r["edge_distortion"]["implausible"], item["implausible"]);
    // The same transfer alone, with --report: the same figures.
    let path = dir.join("alone.json");
    transfer(
        poses.join("p.obj").to_str().unwrap(),
        identity,
        &dir.join("alone.obj"),
        &path,
        &["--correspondence", "none"],
    );
    let alone = &read_json(&path)["transfer"];
    assert_eq!(alone["route"], r["route"]);
    assert_eq!(alone["facing"], r["facing"]);
    for k in ["result", "raw_network"] {
        let (a, b) = (
            alone["edge_distortion"][k].as_f64().unwrap(),
            r["edge_distortion"][k].as_f64().unwrap(),
        );
        assert!((a - b).abs() < 1e-9, "{k}: alone {a}, batch {b}");
    }
}

/// Every key of a report (and of a batch summary's items) is named in docs/REPORTS.md, so the
/// schema cannot grow a field nobody documented.
#[test]
fn every_report_field_is_documented() {
    let tmp = tmpdir("report-doc");
    let path = tmp.path().join("r.json");
    transfer(
        "assets/samples/pose.obj",
        "assets/samples/identity.obj",
        &tmp.path().join("r.glb"),
        &path,
        &["--correspondence", "fit"],
    );
    let doc = std::fs::read_to_string(root().join("docs/REPORTS.md")).unwrap();
    let mut keys = Vec::new();
    fn walk(v: &Value, keys: &mut Vec<String>) {
        match v {
            Value::Object(m) => {
                for (k, v) in m {
                    keys.push(k.clone());
                    walk(v, keys);
                }
            }
            Value::Array(a) => a.iter().for_each(|v| walk(v, keys)),
            _ => {}
        }
    }
    walk(&read_json(&path), &mut keys);
    let o = npt(&[
        "transfer",
        "--pose",
        "assets/samples/pose.obj",
        "--identity",
        "assets/samples/identity_remeshed.obj",
        "-o",
        tmp.path().join("b.obj").to_str().unwrap(),
        "--correspondence",
        "best",
        "--report",
        tmp.path().join("best.json").to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let best = read_json(&tmp.path().join("best.json"));
    assert_eq!(best["transfer"]["candidates"].as_array().unwrap().len(), 3);
    walk(&best, &mut keys);
    keys.sort();
    keys.dedup();
    let missing: Vec<&String> = keys
        .iter()
        .filter(|k| !doc.contains(&format!("`{k}`")))
        .collect();
    assert!(missing.is_empty(), "not in docs/REPORTS.md: {missing:?}");
}
