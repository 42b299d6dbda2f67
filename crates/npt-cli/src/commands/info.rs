//! `npt info`: which files the tools use, or what a weights file or a mesh file holds.

use anyhow::{Context, Result};
use npt_core::tensors::TensorFile;
use std::path::{Path, PathBuf};

/// Without a file: the model, correspondence network, body model and body kit the other commands
/// use when none is named (after $NPT_WEIGHTS, $NPT_CORR_WEIGHTS, $NPT_BODY_MODEL, $NPT_KIT,
/// $NPT_HOME). With one: a weights file's architecture, parameter count and metadata, a body-model
/// file's contents and provenance, or a mesh file's meshes, materials and animations (the names
/// `--mesh` and `--animation` take).
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Examples:\n  npt info   # the files the tools use\n  npt info assets/weights/npt-mid-maxpool.safetensors\n  npt info embedded:npt-mid-maxpool.safetensors   # the copy built into npt\n  npt info embedded:npt-body.safetensors   # the body model the fit route uses\n  npt info assets/samples/pose_animation.glb"
)]
pub struct Args {
    /// Weights or body-model file (safetensors; `embedded:NAME` for a copy built into npt), or a
    /// mesh file (.obj, .gltf, .glb).
    pub weights: Option<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: Args) -> Result<()> {
    let Some(path) = a.weights.clone() else {
        return uses(a.json);
    };
    file_info(&File {
        weights: path,
        json: a.json,
    })
}

/// One file to describe.
struct File {
    weights: PathBuf,
    json: bool,
}

/// What one default file is: where it is and what loading it says.
fn model_entry(path: &Path, what: Result<String>) -> (String, serde_json::Value) {
    let mut text = npt_runtime::describe_weights(path);
    let mut json = serde_json::json!({
        "file": path,
        "embedded": npt_runtime::embedded(path).is_some(),
    });
    match what {
        Ok(s) => {
            text.push_str(&format!(" ({s})"));
            json["summary"] = s.into();
        }
        Err(e) => {
            text.push_str(&format!(" (cannot load: {e:#})"));
            json["error"] = format!("{e:#}").into();
        }
    }
    (text, json)
}

/// `npt info` alone: the files every command uses when none is named.
fn uses(json: bool) -> Result<()> {
    let model_path = npt_runtime::resolve_weights(None);
    let model = model_entry(
        &model_path,
        npt_runtime::load_weights(None, None)
            .map(|w| {
                let c = w.weights.config();
                format!(
                    "{}, {:.2} M multiply-adds per vertex",
                    c.variant,
                    c.macs_per_vertex() as f64 / 1e6
                )
            })
            .map_err(Into::into),
    );
    let corr_path = npt_runtime::resolve_corr_weights(None);
    let corr = model_entry(
        &corr_path,
        npt_runtime::load_corr_weights(&corr_path)
            .map(|w| w.config().architecture.to_string())
            .map_err(Into::into),
    );
    let body_path = npt_runtime::resolve_body_model(None);
    let body = model_entry(&body_path, body_model_summary(&body_path));
    let kit = npt_runtime::locate_kit(None);
    if json {
        let kit = match &kit {
            Ok(p) => serde_json::json!({"file": p, "exists": p.is_file()}),
            Err(e) => serde_json::json!({
                "file": null,
                "looked_in": e.looked.iter().map(|p| serde_json::json!({
                    "place": p.what, "file": p.path})).collect::<Vec<_>>(),
                "error": e.to_string(),
            }),
        };
        let v = serde_json::json!({
            "model": model.1,
            "correspondence_network": corr.1,
            "body_model": body.1,
            "kit": kit,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    println!("model:                  {}", model.0);
    println!("correspondence network: {}", corr.0);
    println!("body model:             {}", body.0);
    match kit {
        Ok(p) if p.is_file() => println!("body kit:               {}", p.display()),
        Ok(p) => println!("body kit:               {} (no such file)", p.display()),
        Err(e) => {
            println!("body kit:               not found; looked in, in order:");
            for p in &e.looked {
                println!("  {p}");
            }
            println!("{}", e.help());
        }
    }
    Ok(())
}

fn file_info(a: &File) -> Result<()> {
    if matches!(
        npt_mesh::extension_of(&a.weights).as_str(),
        "obj" | "gltf" | "glb"
    ) {
        return mesh_info(a);
    }
    let file = match npt_runtime::embedded(&a.weights) {
        Some(e) => TensorFile::from_bytes(e.bytes),
        None => TensorFile::read(&a.weights),
    }
    .with_context(|| format!("cannot read {}", a.weights.display()))?;
    if file.metadata.get("format").map(String::as_str) == Some(npt_body::model::file::FORMAT) {
        return body_model_info(a);
    }
    if npt_core::corr::network_kind(&file).ok() == Some(npt_core::corr::NetworkKind::Corr) {
        return corr_info(a, file);
    }
    // Validates every tensor's name and shape.
    let weights = npt_core::Weights::from_file(file, None)
        .with_context(|| format!("{} is not a valid NPT model", a.weights.display()))?;
    let config = *weights.config();
    let from_meta = weights.config_from_metadata;
    let extra = &weights.unexpected;
    if a.json {
        let v = serde_json::json!({
            "file": a.weights,
            "config": config,
            "config_source": if from_meta { "metadata" } else { "inferred from shapes" },
            "parameters": config.parameter_count(),
            "tensors": config.tensor_shapes().len(),
            "macs_per_vertex": config.macs_per_vertex(),
            "provenance": weights.provenance(),
            "unexpected_tensors": extra,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    println!("file:        {}", npt_runtime::describe_weights(&a.weights));
    println!(
        "variant:     {}{}",
        config.variant,
        if from_meta {
            ""
        } else {
            " (no metadata: assumed)"
        }
    );
    println!("encoder:     3 -> {:?}", config.encoder_widths);
    println!(
        "decoder:     {} -> {:?} -> 3",
        config.bottleneck(),
        config.decoder_widths
    );
    println!(
        "parameters:  {} in {} tensors ({:.1} MiB f32)",
        config.parameter_count(),
        config.tensor_shapes().len(),
        config.parameter_count() as f64 * 4.0 / (1 << 20) as f64
    );
    print_cost_and_provenance(config.macs_per_vertex(), &weights.provenance());
    if !extra.is_empty() {
        println!("unused tensors: {}", extra.join(", "));
    }
    Ok(())
}

fn mesh_info(a: &File) -> Result<()> {
    let path = &a.weights;
    let ext = npt_mesh::extension_of(path);
    let (meshes, animations) = if ext == "obj" {
        (Vec::new(), Vec::new())
    } else {
        let meshes = npt_mesh::gltf::list_meshes(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let anims = npt_mesh::gltf::list_animations(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        (meshes, anims)
    };
    let mesh =
        npt_mesh::load_mesh(path).with_context(|| format!("cannot read {}", path.display()))?;
    let (lo, hi) = mesh.bounds();
    let materials: Vec<String> = mesh
        .surface
        .materials
        .iter()
        .enumerate()
        .map(|(i, m)| m.name.clone().unwrap_or_else(|| format!("material {i}")))
        .collect();
    if a.json {
        let v = serde_json::json!({
            "file": path,
            "default_mesh": {"vertices": mesh.vertex_count(), "triangles": mesh.triangles.len(),
                "uvs": mesh.uvs.is_some(), "materials": materials,
                "bounds": [lo.to_array(), hi.to_array()]},
            "meshes": meshes.iter().map(|m| serde_json::json!({"index": m.index, "name": m.name,
                "vertices": m.vertices, "primitives": m.primitives, "morph_targets": m.morph_targets,
                "skinned": m.skinned})).collect::<Vec<_>>(),
            "animations": animations.iter().map(|x| serde_json::json!({"index": x.index,
                "name": x.name, "start": x.start, "end": x.end, "channels": x.channels}))
                .collect::<Vec<_>>(),
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    println!(
        "{}: {} vertices, {} triangles, UVs {}, bounds {:?} .. {:?}",
        path.display(),
        mesh.vertex_count(),
        mesh.triangles.len(),
        if mesh.uvs.is_some() { "yes" } else { "no" },
        lo.to_array(),
        hi.to_array()
    );
    if !materials.is_empty() {
        println!("  materials: {}", materials.join(", "));
    }
    for m in &meshes {
        println!(
            "  mesh {} {:?}: {} vertices, {} primitive(s){}{}",
            m.index,
            m.name.as_deref().unwrap_or("unnamed"),
            m.vertices,
            m.primitives,
            if m.skinned { ", skinned" } else { "" },
            if m.morph_targets > 0 {
                format!(", {} morph targets", m.morph_targets)
            } else {
                String::new()
            }
        );
    }
    for x in &animations {
        println!(
            "  animation {} {:?}: {:.3} .. {:.3} s, {} channels",
            x.index,
            x.name.as_deref().unwrap_or("unnamed"),
            x.start,
            x.end,
            x.channels
        );
    }
    Ok(())
}

/// A correspondence network's file (`--correspondence learned`).
fn corr_info(a: &File, file: TensorFile) -> Result<()> {
    let w = npt_core::corr::CorrWeights::from_file(file).with_context(|| {
        format!(
            "{} is not a valid correspondence network",
            a.weights.display()
        )
    })?;
    let c = *w.config();
    if a.json {
        let v = serde_json::json!({
            "file": a.weights,
            "network": "correspondence",
            "config": serde_json::from_str::<serde_json::Value>(&c.to_json())?,
            "config_source": if w.config_from_metadata { "metadata" } else { "inferred from shapes" },
            "parameters": c.parameter_count(),
            "macs_per_vertex": c.macs_per_vertex(),
            "provenance": w.provenance(),
            "unexpected_tensors": w.unexpected,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    println!("file:        {}", npt_runtime::describe_weights(&a.weights));
    println!(
        "network:     correspondence ({}), widths {:?}",
        c.architecture, c.widths
    );
    println!(
        "parameters:  {} ({:.1} MiB f32)",
        c.parameter_count(),
        c.parameter_count() as f64 * 4.0 / (1 << 20) as f64
    );
    print_cost_and_provenance(c.macs_per_vertex(), &w.provenance());
    if !w.unexpected.is_empty() {
        println!("unexpected tensors (ignored): {}", w.unexpected.join(", "));
    }
    Ok(())
}

/// The lines every network's description ends with: its cost and the provenance its file records.
fn print_cost_and_provenance(macs_per_vertex: usize, provenance: &serde_json::Value) {
    println!(
        "cost:        {:.2} M multiply-adds per vertex",
        macs_per_vertex as f64 / 1e6
    );
    if let Some(obj) = provenance.as_object() {
        for (k, v) in obj {
            println!("{:<12} {}", format!("{k}:"), v);
        }
    }
}

/// A body-model file's bytes (the built-in copy `embedded:npt-body.safetensors` names, or a file).
fn body_model_bytes(path: &Path) -> Result<std::borrow::Cow<'static, [u8]>> {
    Ok(match npt_runtime::embedded(path) {
        Some(e) => std::borrow::Cow::Borrowed(e.bytes),
        None => std::borrow::Cow::Owned(
            std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?,
        ),
    })
}

/// One line on a body model: its size and what it learnt from (the whole file is checked).
fn body_model_summary(path: &Path) -> Result<String> {
    let model = npt_runtime::load_body_model(path)?;
    let info = npt_body::ModelFileInfo::read(&body_model_bytes(path)?)?;
    let sets: Vec<&str> = info
        .provenance
        .identity_sets
        .keys()
        .map(String::as_str)
        .collect();
    Ok(format!(
        "{} shape components, {} vertices, {} bones, from {} kit identities ({})",
        model.shape_count(),
        model.vertex_count(),
        model.bone_count(),
        model.identities().len(),
        sets.join(", ")
    ))
}

/// A body-model file (`--body-model`; the fit route's shape space, skeleton and pose prior).
fn body_model_info(a: &File) -> Result<()> {
    let path = &a.weights;
    let model = npt_runtime::load_body_model(path)?;
    let info = npt_body::ModelFileInfo::read(&body_model_bytes(path)?)?;
    let p = &info.provenance;
    let kit: serde_json::Value = serde_json::from_str(&p.kit).unwrap_or_default();
    if a.json {
        let v = serde_json::json!({
            "file": path,
            "format_version": info.format_version,
            "bytes": info.bytes,
            "components": info.components,
            "components_dtype": info.components_dtype,
            "vertices": info.vertices,
            "bones": info.bones,
            "identity_sets": p.identity_sets,
            "pose_prior_sets": p.pose_prior_sets,
            "only_training_data": info.check_training_sets().is_ok(),
            "command": p.command,
            "kit": kit,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    println!("file:        {}", npt_runtime::describe_weights(path));
    println!(
        "body model:  {} shape components ({}), {} vertices, {} triangles, {} bones, {:.1} MB",
        info.components,
        info.components_dtype,
        info.vertices,
        model.triangles().len(),
        info.bones,
        info.bytes as f64 / 1e6
    );
    for (set, ids) in &p.identity_sets {
        println!("identities:  {} from the kit's `{set}` set", ids.len());
    }
    println!(
        "pose prior:  from the kit's {} poses",
        p.pose_prior_sets.join(", ")
    );
    if let Err(e) = info.check_training_sets() {
        println!("warning:     {e}");
    }
    println!("made by:     {}", p.command);
    println!("kit:         {kit}");
    Ok(())
}
