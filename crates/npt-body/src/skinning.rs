//! Forward kinematics (Anny `local-ref`) and linear blend skinning.
//!
//! For bone c with parent p, rest pose P_c = [R_c | h_c], reference orientation U_c and delta rotation
//! D_c (the root alone also has a translation d_0), Anny 0.6.2's `local-ref` forward kinematics (read
//! from its code; the kit's `check_*` meshes hold Anny's own output to test against) is
//! W_0 = [U_0^T D_0 U_0 | U_0^T d_0], W_c = W_p [U_p^T D_c U_c | U_p^T q_c], q_c = A_p (h_c - h_p),
//! A_p = U_p R_p^T, and skinning transforms T_c = W_c P_c^-1. Writing W_c = [G_c U_c | w_c] turns this
//! into G_0 = U_0^T D_0, w_0 = U_0^T d_0, G_c = G_p D_c, w_c = w_p + G_p q_c and T_c = [G_c A_c | w_c -
//! G_c A_c h_c]: one 3x3 product per bone. The chain runs in f64 (it is tiny), the skinning in f32.

use glam::{DMat3, DVec3, Mat3, Vec3};

/// What every identity shares: the bone tree and the reference orientations.
#[derive(Clone)]
pub(crate) struct Rig {
    /// Parent of each bone; `None` for the root. Parents precede their children.
    pub parents: Vec<Option<usize>>,
    pub ref_orientations: Vec<DMat3>,
}

/// One identity's constants for posing.
#[derive(Clone)]
pub(crate) struct IdentityRig {
    /// A_c = U_c R_c^T.
    pub a: Vec<DMat3>,
    /// Rest bone heads h_c.
    pub heads: Vec<DVec3>,
    /// q_c = A_p (h_c - h_p); zero for the root.
    pub q: Vec<DVec3>,
}

impl IdentityRig {
    /// `rest_rotations` R_c and `heads` h_c from the identity's rest bone poses.
    pub fn new(rig: &Rig, rest_rotations: &[DMat3], heads: Vec<DVec3>) -> Self {
        let a: Vec<DMat3> = rig
            .ref_orientations
            .iter()
            .zip(rest_rotations)
            .map(|(u, r)| *u * r.transpose())
            .collect();
        let q = rig
            .parents
            .iter()
            .enumerate()
            .map(|(c, p)| p.map_or(DVec3::ZERO, |p| a[p] * (heads[c] - heads[p])))
            .collect();
        Self { a, heads, q }
    }
}

/// A rigid skinning transform x -> rot x + trans.
#[derive(Clone, Copy)]
pub(crate) struct Transform {
    pub rot: Mat3,
    pub trans: Vec3,
}

/// Rodrigues' formula for an axis-angle vector (radians), with the series near zero angle.
pub fn rotvec_to_matrix(r: [f32; 3]) -> DMat3 {
    let v = DVec3::new(r[0] as f64, r[1] as f64, r[2] as f64);
    let t2 = v.length_squared();
    let (a, b) = if t2 < 1e-12 {
        (1.0 - t2 / 6.0, 0.5 - t2 / 24.0)
    } else {
        let t = t2.sqrt();
        (t.sin() / t, (1.0 - t.cos()) / t2)
    };
    let k = DMat3::from_cols(
        DVec3::new(0.0, v.z, -v.y),
        DVec3::new(-v.z, 0.0, v.x),
        DVec3::new(v.y, -v.x, 0.0),
    );
    DMat3::IDENTITY + k * a + (k * k) * b
}

/// Skinning transforms T_c of one identity in one pose (`rotvecs` has one entry per bone).
pub(crate) fn bone_transforms(
    rig: &Rig,
    ident: &IdentityRig,
    rotvecs: &[[f32; 3]],
    translation: [f32; 3],
) -> Vec<Transform> {
    let rotations: Vec<DMat3> = rotvecs.iter().map(|&r| rotvec_to_matrix(r)).collect();
    let d0 = DVec3::new(
        translation[0] as f64,
        translation[1] as f64,
        translation[2] as f64,
    );
    let chain = Chain::new(
        rig,
        ident,
        &rotations,
        rig.ref_orientations[0].transpose() * d0,
    );
    (0..rig.parents.len())
        .map(|c| {
            let (rot, trans) = chain.transform(ident, c);
            Transform {
                rot: rot.as_mat3(),
                trans: trans.as_vec3(),
            }
        })
        .collect()
}

/// The posed chain in world terms: G_c (bone c's world orientation without U_c) and w_c (its joint).
pub(crate) struct Chain {
    pub g: Vec<DMat3>,
    pub w: Vec<DVec3>,
}

impl Chain {
    /// `rotations` D_c (one per bone) and the root joint w_0 = U_0^T d_0.
    pub fn new(rig: &Rig, ident: &IdentityRig, rotations: &[DMat3], root: DVec3) -> Self {
        let n = rig.parents.len();
        let mut g = vec![DMat3::IDENTITY; n];
        let mut w = vec![DVec3::ZERO; n];
        g[0] = rig.ref_orientations[0].transpose() * rotations[0];
        w[0] = root;
        for c in 1..n {
            if let Some(p) = rig.parents[c] {
                g[c] = g[p] * rotations[c];
                w[c] = w[p] + g[p] * ident.q[c];
            }
        }
        Self { g, w }
    }

    /// Bone c's skinning transform x -> rot x + trans in f64: rot = G_c A_c, trans = w_c - rot h_c.
    pub fn transform(&self, ident: &IdentityRig, c: usize) -> (DMat3, DVec3) {
        let rot = self.g[c] * ident.a[c];
        (rot, self.w[c] - rot * ident.heads[c])
    }
}

/// Per-vertex bone influences in compressed rows (zero weights dropped).
#[derive(Clone)]
pub(crate) struct Influences {
    pub offsets: Vec<u32>,
    pub bones: Vec<u16>,
    pub weights: Vec<f32>,
}

/// v' = (sum_k w_k T_k) v: the blended transform applied to each rest vertex.
pub(crate) fn skin(rest: &[Vec3], influences: &Influences, transforms: &[Transform]) -> Vec<Vec3> {
    rest.iter()
        .enumerate()
        .map(|(i, v)| {
            let (s, e) = (
                influences.offsets[i] as usize,
                influences.offsets[i + 1] as usize,
            );
            let mut rot = Mat3::ZERO;
            let mut trans = Vec3::ZERO;
            for k in s..e {
                let t = &transforms[influences.bones[k] as usize];
                let wk = influences.weights[k];
                rot += t.rot * wk;
                trans += t.trans * wk;
            }
            rot * *v + trans
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rodrigues_turns_x_into_y_about_z() {
        let m = rotvec_to_matrix([0.0, 0.0, std::f32::consts::FRAC_PI_2]);
        assert!((m * DVec3::X - DVec3::Y).length() < 1e-7);
        let tiny = rotvec_to_matrix([1e-8, 0.0, 0.0]);
        assert!((tiny * DVec3::Y - DVec3::new(0.0, 1.0, 1e-8)).length() < 1e-12);
        assert_eq!(rotvec_to_matrix([0.0; 3]), DMat3::IDENTITY);
    }
}
