//! The node tree of one scene: parents, local transforms, world matrices.

use super::Source;
use crate::MeshError;
use glam::{Mat4, Quat, Vec3};

/// A node's local transform as translation, rotation, scale (what animations drive).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Trs {
    pub t: Vec3,
    pub r: Quat,
    pub s: Vec3,
    /// Set when the node gave a matrix that is not a clean TRS; used as is unless animated.
    pub matrix: Option<Mat4>,
}

impl Trs {
    pub fn matrix(&self) -> Mat4 {
        self.matrix
            .unwrap_or_else(|| Mat4::from_scale_rotation_translation(self.s, self.r, self.t))
    }
}

pub(crate) struct SceneGraph {
    pub parents: Vec<Option<usize>>,
    /// Nodes of the scene, parents before children.
    pub order: Vec<usize>,
    pub rest: Vec<Trs>,
}

impl SceneGraph {
    /// The default scene (or the first, or every root node when there are no scenes).
    pub fn new(src: &Source) -> Result<Self, MeshError> {
        let doc = &src.doc;
        let n = doc.nodes().len();
        let mut parents = vec![None; n];
        for node in doc.nodes() {
            for c in node.children() {
                if parents[c.index()].is_some() || c.index() == node.index() {
                    return Err(src.invalid(format!(
                        "node {} has more than one parent (the node tree must be a forest)",
                        c.index()
                    )));
                }
                parents[c.index()] = Some(node.index());
            }
        }
        let roots: Vec<usize> = match doc.default_scene().or_else(|| doc.scenes().next()) {
            Some(s) => s.nodes().map(|n| n.index()).collect(),
            None => (0..n).filter(|&i| parents[i].is_none()).collect(),
        };
        let nodes: Vec<gltf::Node> = doc.nodes().collect();
        let mut order = Vec::with_capacity(n);
        let mut seen = vec![false; n];
        let mut stack: Vec<usize> = roots.into_iter().rev().collect();
        while let Some(i) = stack.pop() {
            if std::mem::replace(&mut seen[i], true) {
                return Err(src.invalid("node hierarchy has a cycle"));
            }
            order.push(i);
            if let Some(node) = nodes.get(i) {
                stack.extend(node.children().map(|c| c.index()));
            }
        }
        let rest = doc
            .nodes()
            .map(|node| match node.transform() {
                gltf::scene::Transform::Decomposed {
                    translation,
                    rotation,
                    scale,
                } => Trs {
                    t: Vec3::from(translation),
                    r: Quat::from_array(rotation).normalize(),
                    s: Vec3::from(scale),
                    matrix: None,
                },
                gltf::scene::Transform::Matrix { matrix } => {
                    let m = Mat4::from_cols_array_2d(&matrix);
                    let (s, r, t) = m.to_scale_rotation_translation();
                    Trs {
                        t,
                        r,
                        s,
                        matrix: Some(m),
                    }
                }
            })
            .collect();
        Ok(Self {
            parents,
            order,
            rest,
        })
    }

    /// World matrices for the given local transforms (nodes outside the scene get their local one).
    pub fn world(&self, locals: &[Trs]) -> Vec<Mat4> {
        let mut world: Vec<Mat4> = locals.iter().map(Trs::matrix).collect();
        for &i in &self.order {
            if let Some(p) = self.parents[i] {
                world[i] = world[p] * world[i];
            }
        }
        world
    }
}
