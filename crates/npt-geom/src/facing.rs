//! Which way a body faces in its file, and what the geometry alone says about it: a standing
//! body's feet ([`facing_from_shape`]) and, between two bodies of one template, a robust rigid fit
//! through their shared vertex order ([`yaw_by_order`]). The network's plausibility search, for
//! what geometry leaves open, is `npt_core::facing`.

mod order;
mod shape;

pub use order::{yaw_by_order, yaw_by_order_with, OrderYaw, ORDER_MARGIN, QUARTER_TOLERANCE_DEG};
pub use shape::{facing_from_shape, ShapeFacing};

use glam::Vec3;

/// The lowest z of `points` and their height along z; `None` when they have no (finite) height.
fn z_extent(points: &[Vec3]) -> Option<(f32, f32)> {
    let (lo, hi) = points
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.z), hi.max(p.z))
        });
    let height = hi - lo;
    (height.is_finite() && height > 0.0).then_some((lo, height))
}

/// The height of `points` along z (see [`z_extent`]).
fn height(points: &[Vec3]) -> Option<f32> {
    z_extent(points).map(|(_, h)| h)
}

/// The direction a body faces, named in glTF's axes (Y up, +Z is glTF's front). A Z-up file uses the
/// names of its axes once mapped to Y up (the same map the up axis applies), so Anny's and the kit's
/// front (-Y with Z up) is `PlusZ` too: the default everywhere.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub enum Facing {
    #[default]
    PlusZ,
    MinusZ,
    PlusX,
    MinusX,
}

impl Facing {
    pub const ALL: [Facing; 4] = [Facing::PlusZ, Facing::PlusX, Facing::MinusZ, Facing::MinusX];

    /// Counter-clockwise quarter turns about the network's up axis (seen from above) that bring a
    /// body facing this way to the network's front.
    pub fn turns(self) -> u8 {
        match self {
            Facing::PlusZ => 0,
            Facing::MinusX => 1,
            Facing::MinusZ => 2,
            Facing::PlusX => 3,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Facing::PlusZ => "+z",
            Facing::MinusZ => "-z",
            Facing::PlusX => "+x",
            Facing::MinusX => "-x",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.name() == s)
    }
}

impl std::fmt::Display for Facing {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// `p` turned by `turns` counter-clockwise quarter turns about Z. Exact in floating point (only
/// swaps and sign changes), so a turned mesh turned back is bit-identical.
pub fn quarter_turns(p: Vec3, turns: u8) -> Vec3 {
    match turns % 4 {
        0 => p,
        1 => Vec3::new(-p.y, p.x, p.z),
        2 => Vec3::new(-p.x, -p.y, p.z),
        _ => Vec3::new(p.y, -p.x, p.z),
    }
}

/// Whether a side's facing is known or to be found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FacingChoice {
    /// Find it: see [`detect_facing`].
    #[default]
    Auto,
    Fixed(Facing),
}

impl FacingChoice {
    /// The facing when it is given.
    pub fn known(self) -> Option<Facing> {
        match self {
            FacingChoice::Fixed(f) => Some(f),
            FacingChoice::Auto => None,
        }
    }

    /// The facing when given, else the files' convention (`+z`): what a side keeps unless
    /// detection finds a clearly better turn.
    pub fn or_convention(self) -> Facing {
        self.known().unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quarter_turns_bring_each_facing_to_the_network_front() {
        // The network's front is -Y; a body facing `f` has its front along these network axes
        // (glTF names, mapped from Y up: +Z -> -Y, +X -> +X).
        let front_of = |f: Facing| match f {
            Facing::PlusZ => Vec3::NEG_Y,
            Facing::MinusZ => Vec3::Y,
            Facing::PlusX => Vec3::X,
            Facing::MinusX => Vec3::NEG_X,
        };
        for f in Facing::ALL {
            assert_eq!(quarter_turns(front_of(f), f.turns()), Vec3::NEG_Y, "{f}");
            let p = Vec3::new(0.3, -1.7, 0.9);
            assert_eq!(quarter_turns(quarter_turns(p, f.turns()), 4 - f.turns()), p);
            assert_eq!(Facing::parse(f.name()), Some(f));
        }
        assert_eq!(Facing::parse("+y"), None);
    }
}
