//! Colours for the paper's experiments, live: vertex-index colours (Fig. 8) and the error heat
//! map. The shuffles, pose noise and per-vertex error themselves are npt-core's
//! (`npt_geom::perturb`, `npt_geom::metrics::vertex_errors`), shared with `npt eval`.

/// Rainbow by vertex index (the paper's Fig. 8): neighbouring indices get neighbouring hues.
pub fn index_colors(n: usize) -> Vec<[f32; 3]> {
    let denom = n.max(2) as f32 - 1.0;
    (0..n).map(|i| hue(0.85 * i as f32 / denom)).collect()
}

/// A fully saturated hue, `t` in [0, 1], as linear RGB.
fn hue(t: f32) -> [f32; 3] {
    let h = t.fract() * 6.0;
    let x = 1.0 - (h % 2.0 - 1.0).abs();
    let (r, g, b) = match h as u32 {
        0 => (1.0, x, 0.0),
        1 => (x, 1.0, 0.0),
        2 => (0.0, 1.0, x),
        3 => (0.0, x, 1.0),
        4 => (x, 0.0, 1.0),
        _ => (1.0, 0.0, x),
    };
    [r, g, b].map(srgb_to_linear)
}

/// Heat-map colour for `t` in [0, 1]: dark blue (no error) through green and yellow to red.
pub fn heat(t: f32) -> [f32; 3] {
    const STOPS: [[f32; 3]; 5] = [
        [0.16, 0.20, 0.55],
        [0.10, 0.60, 0.80],
        [0.35, 0.80, 0.30],
        [0.98, 0.85, 0.20],
        [0.85, 0.12, 0.10],
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        1.0
    };
    let x = t * (STOPS.len() - 1) as f32;
    let i = (x as usize).min(STOPS.len() - 2);
    let f = x - i as f32;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    [0, 1, 2].map(|k| srgb_to_linear(a[k] + (b[k] - a[k]) * f))
}

pub fn heat_colors(errors: &[f32], max: f32) -> Vec<[f32; 3]> {
    let inv = if max > 0.0 { 1.0 / max } else { 0.0 };
    errors.iter().map(|&e| heat(e * inv)).collect()
}

/// The colour scale of the heat map: the 95th percentile, so a few bad vertices do not wash out
/// the rest.
pub fn error_scale(errors: &[f32]) -> f32 {
    let mut v: Vec<f32> = errors.iter().copied().filter(|e| e.is_finite()).collect();
    if v.is_empty() {
        return 0.0;
    }
    let k = ((v.len() - 1) as f32 * 0.95) as usize;
    let (_, kth, _) = v.select_nth_unstable_by(k, f32::total_cmp);
    *kth
}

pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colour_ramps_stay_in_range() {
        for c in index_colors(100)
            .into_iter()
            .chain((0..=10).map(|i| heat(i as f32 / 10.0)))
        {
            assert!(c.iter().all(|&x| (0.0..=1.0).contains(&x)), "{c:?}");
        }
        assert_eq!(heat(f32::NAN), heat(1.0));
        assert!((error_scale(&(0..101).map(|i| i as f32).collect::<Vec<_>>()) - 95.0).abs() < 1e-6);
    }
}
