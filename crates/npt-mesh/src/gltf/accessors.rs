//! Accessor types checked before the gltf crate reads them: its readers assume the types the spec
//! allows for each attribute and hit `unreachable!()` on others (found by `cargo fuzz`). Positions
//! and normals are read here, in every type `KHR_mesh_quantization` allows (files from gltfpack
//! and from `npt --compress quantize`).

use super::Source;
use crate::MeshError;
use glam::Vec3;
use gltf::accessor::{DataType, Dimensions};
use gltf::Semantic;

const FLOAT: &[DataType] = &[DataType::F32];
/// POSITION and its morph targets under `KHR_mesh_quantization` (normalized or not).
const QUANTIZED: &[DataType] = &[
    DataType::F32,
    DataType::I8,
    DataType::U8,
    DataType::I16,
    DataType::U16,
];
/// NORMAL and its morph targets under `KHR_mesh_quantization` (normalized only).
const SNORM: &[DataType] = &[DataType::F32, DataType::I8, DataType::I16];
const UNORM: &[DataType] = &[DataType::F32, DataType::U8, DataType::U16];
const ANY_NORM: &[DataType] = &[
    DataType::F32,
    DataType::I8,
    DataType::U8,
    DataType::I16,
    DataType::U16,
];

fn expect(
    src: &Source,
    a: &gltf::Accessor,
    what: &str,
    types: &[DataType],
    dims: Dimensions,
) -> Result<(), MeshError> {
    if types.contains(&a.data_type()) && a.dimensions() == dims {
        Ok(())
    } else {
        Err(src.invalid(format!(
            "accessor {} ({what}) is {:?} {:?}; glTF allows {types:?} {dims:?} there",
            a.index(),
            a.data_type(),
            a.dimensions()
        )))
    }
}

/// Every attribute npt reads from a primitive, its indices and morph target positions.
pub(crate) fn check_primitive(src: &Source, prim: &gltf::Primitive) -> Result<(), MeshError> {
    for (semantic, a) in prim.attributes() {
        match semantic {
            Semantic::Positions => expect(src, &a, "POSITION", QUANTIZED, Dimensions::Vec3)?,
            Semantic::Normals => expect(src, &a, "NORMAL", SNORM, Dimensions::Vec3)?,
            Semantic::TexCoords(_) => expect(src, &a, "TEXCOORD", UNORM, Dimensions::Vec2)?,
            Semantic::Joints(_) => expect(
                src,
                &a,
                "JOINTS",
                &[DataType::U8, DataType::U16],
                Dimensions::Vec4,
            )?,
            Semantic::Weights(_) => expect(src, &a, "WEIGHTS", UNORM, Dimensions::Vec4)?,
            _ => {}
        }
    }
    if let Some(i) = prim.indices() {
        expect(
            src,
            &i,
            "indices",
            &[DataType::U8, DataType::U16, DataType::U32],
            Dimensions::Scalar,
        )?;
    }
    for t in prim.morph_targets() {
        if let Some(p) = t.positions() {
            expect(
                src,
                &p,
                "morph target POSITION",
                QUANTIZED,
                Dimensions::Vec3,
            )?;
        }
    }
    Ok(())
}

/// A VEC3 accessor (checked by [`check_primitive`]) as floats: normalized integers map to
/// [-1, 1] or [0, 1] as the glTF spec defines, plain integers keep their value.
pub(crate) fn read_vec3(src: &Source, a: &gltf::Accessor) -> Result<Vec<Vec3>, MeshError> {
    fn read<T: gltf::accessor::Item + Copy>(
        src: &Source,
        a: &gltf::Accessor,
        to_f32: impl Fn(T) -> f32,
    ) -> Option<Vec<Vec3>> {
        let it = gltf::accessor::Iter::<[T; 3]>::new(a.clone(), |b| src.buffer(b))?;
        Some(it.map(|v| Vec3::from(v.map(&to_f32))).collect())
    }
    match (a.view(), a.sparse()) {
        // The spec: an accessor without a buffer view (or sparse values) is all zeros.
        (None, None) => return Ok(vec![Vec3::ZERO; a.count()]),
        // The gltf crate computes `count - 1` for sparse accessors.
        (_, Some(s)) if s.count() == 0 || a.count() == 0 => {
            return Err(src.invalid(format!("accessor {} is sparse with no entries", a.index())))
        }
        _ => {}
    }
    let norm = a.normalized();
    let data = match a.data_type() {
        DataType::F32 => read::<f32>(src, a, |x| x),
        DataType::I8 if norm => read::<i8>(src, a, |x| (f32::from(x) / 127.0).max(-1.0)),
        DataType::U8 if norm => read::<u8>(src, a, |x| f32::from(x) / 255.0),
        DataType::I16 if norm => read::<i16>(src, a, |x| (f32::from(x) / 32767.0).max(-1.0)),
        DataType::U16 if norm => read::<u16>(src, a, |x| f32::from(x) / 65535.0),
        DataType::I8 => read::<i8>(src, a, f32::from),
        DataType::U8 => read::<u8>(src, a, f32::from),
        DataType::I16 => read::<i16>(src, a, f32::from),
        DataType::U16 => read::<u16>(src, a, f32::from),
        other => {
            return Err(src.invalid(format!(
                "accessor {} is {other:?}, not a vertex attribute type",
                a.index()
            )))
        }
    };
    data.ok_or_else(|| src.invalid(format!("accessor {} points outside its buffer", a.index())))
}

/// An animation channel's key times and values.
pub(crate) fn check_channel(src: &Source, ch: &gltf::animation::Channel) -> Result<(), MeshError> {
    use gltf::animation::Property;
    let s = ch.sampler();
    expect(
        src,
        &s.input(),
        "animation input",
        FLOAT,
        Dimensions::Scalar,
    )?;
    let out = s.output();
    match ch.target().property() {
        Property::Translation | Property::Scale => {
            expect(src, &out, "animation output", FLOAT, Dimensions::Vec3)
        }
        Property::Rotation => expect(src, &out, "animation output", ANY_NORM, Dimensions::Vec4),
        Property::MorphTargetWeights => {
            expect(src, &out, "animation output", ANY_NORM, Dimensions::Scalar)
        }
    }
}

pub(crate) fn check_skin(src: &Source, skin: &gltf::Skin) -> Result<(), MeshError> {
    match skin.inverse_bind_matrices() {
        Some(a) => expect(src, &a, "inverse bind matrices", FLOAT, Dimensions::Mat4),
        None => Ok(()),
    }
}
