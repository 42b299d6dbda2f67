//! Surface appearance carried from an identity file to the results: which triangles use which material.

use std::path::PathBuf;

/// An image a material samples, kept as the source file's encoded bytes (PNG or JPEG).
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    pub bytes: Vec<u8>,
    pub mime_type: String,
}

/// The parts of a glTF metallic-roughness material that npt carries over (factors, base colour
/// texture, double-sidedness, alpha mode). OBJ materials carry only their name; their library is
/// referenced, not parsed.
#[derive(Debug, Clone, PartialEq)]
pub struct Material {
    pub name: Option<String>,
    pub base_color_factor: [f32; 4],
    pub metallic_factor: f32,
    pub roughness_factor: f32,
    pub base_color_texture: Option<Image>,
    pub double_sided: bool,
    /// "OPAQUE", "MASK" or "BLEND".
    pub alpha_mode: String,
    pub alpha_cutoff: Option<f32>,
}

impl Default for Material {
    fn default() -> Self {
        Self {
            name: None,
            base_color_factor: [1.0; 4],
            metallic_factor: 1.0,
            roughness_factor: 1.0,
            base_color_texture: None,
            double_sided: false,
            alpha_mode: "OPAQUE".into(),
            alpha_cutoff: None,
        }
    }
}

/// A run of consecutive triangles drawn with one material (`None`: the format's default material).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MaterialGroup {
    pub first_triangle: u32,
    pub triangle_count: u32,
    pub material: Option<usize>,
}

/// Materials and the triangle groups that use them. Empty for meshes that had none.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Surface {
    pub materials: Vec<Material>,
    /// In triangle order, covering every triangle when not empty.
    pub groups: Vec<MaterialGroup>,
    /// The OBJ material library the source named (`mtllib`), resolved against the source's folder.
    pub obj_mtllib: Option<PathBuf>,
}

impl Surface {
    /// Groups that cover `triangle_count` triangles: the stored ones when they are consistent,
    /// else one group with no material.
    pub fn groups_for(&self, triangle_count: usize) -> Vec<MaterialGroup> {
        let mut next = 0u64;
        let consistent = !self.groups.is_empty()
            && self.groups.iter().all(|g| {
                let ok = u64::from(g.first_triangle) == next
                    && g.material.is_none_or(|m| m < self.materials.len());
                next += u64::from(g.triangle_count);
                ok
            })
            && next == triangle_count as u64;
        if consistent {
            self.groups.clone()
        } else {
            vec![MaterialGroup {
                first_triangle: 0,
                triangle_count: triangle_count as u32,
                material: None,
            }]
        }
    }

    /// Appends `count` triangles drawn with `material`, merging with the previous group when equal.
    pub fn push_group(&mut self, first_triangle: u32, count: u32, material: Option<usize>) {
        if count == 0 {
            return;
        }
        if let Some(last) = self.groups.last_mut() {
            if last.material == material
                && last.first_triangle + last.triangle_count == first_triangle
            {
                last.triangle_count += count;
                return;
            }
        }
        self.groups.push(MaterialGroup {
            first_triangle,
            triangle_count: count,
            material,
        });
    }
}
