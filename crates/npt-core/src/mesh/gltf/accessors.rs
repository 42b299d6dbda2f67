//! Accessor types checked before the gltf crate reads them: its readers assume the types the spec
//! allows for each attribute and hit `unreachable!()` on others (found by `cargo fuzz`).

use super::Source;
use crate::mesh::MeshError;
use gltf::accessor::{DataType, Dimensions};
use gltf::Semantic;

const FLOAT: &[DataType] = &[DataType::F32];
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
            Semantic::Positions => expect(src, &a, "POSITION", FLOAT, Dimensions::Vec3)?,
            Semantic::Normals => expect(src, &a, "NORMAL", FLOAT, Dimensions::Vec3)?,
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
            expect(src, &p, "morph target POSITION", FLOAT, Dimensions::Vec3)?;
        }
    }
    Ok(())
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
