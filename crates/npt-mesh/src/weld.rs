//! Welding: vertices at the same position (glTF splits them at UV seams and between primitives)
//! become one point for the network, and results are mapped back to every copy.

use glam::Vec3;
use std::collections::HashMap;

/// Unique points in first-seen order, and for each input vertex the index of its point.
#[derive(Debug, Clone, PartialEq)]
pub struct Welded {
    pub points: Vec<Vec3>,
    pub map: Vec<u32>,
}

impl Welded {
    /// Merges vertices with bit-identical positions (seams are exact copies; a tolerance would
    /// also merge separate surfaces that touch, such as lips).
    pub fn new(positions: &[Vec3]) -> Self {
        let mut index: HashMap<[u32; 3], u32> = HashMap::with_capacity(positions.len());
        let mut points = Vec::with_capacity(positions.len());
        let map = positions
            .iter()
            .map(|p| {
                // -0.0 and 0.0 are the same point.
                let key = (*p + Vec3::ZERO).to_array().map(f32::to_bits);
                *index.entry(key).or_insert_with(|| {
                    points.push(*p);
                    (points.len() - 1) as u32
                })
            })
            .collect();
        Self { points, map }
    }

    /// True when nothing was merged.
    pub fn is_identity(&self) -> bool {
        self.points.len() == self.map.len()
    }

    /// Per-point values spread back to every original vertex.
    pub fn unweld(&self, values: &[Vec3]) -> Vec<Vec3> {
        self.map.iter().map(|&i| values[i as usize]).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merges_exact_copies_only_and_maps_back() {
        let p = [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(-0.0, 0.0, 0.0),
            Vec3::new(1.0, 1e-7, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
        ];
        let w = Welded::new(&p);
        assert_eq!(w.points.len(), 3);
        assert_eq!(w.map, vec![0, 1, 0, 2, 1]);
        assert!(!w.is_identity());
        let back = w.unweld(&[Vec3::X, Vec3::Y, Vec3::Z]);
        assert_eq!(back, vec![Vec3::X, Vec3::Y, Vec3::X, Vec3::Z, Vec3::Y]);
    }
}
