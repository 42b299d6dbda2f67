//! Animated pose sources: a sequence of pose meshes played back in the pose viewport, with every
//! frame transferred in the background.

use crate::worker::Posed;
use glam::Vec3;
use npt_body::{Kit, PoseRef};
use npt_mesh::UpAxis;
use npt_mesh::{load_pose_sequence, SequenceOptions};
use std::path::Path;
use std::time::Duration;

/// Frames of one animated pose mesh (shared faces).
#[derive(Debug, Clone)]
pub struct Sequence {
    pub name: String,
    pub frames: Vec<Vec<Vec3>>,
    pub triangles: Vec<[u32; 3]>,
    pub fps: f32,
    /// Up axis of the source file (Y for glTF).
    pub up: UpAxis,
}

/// Loads an animated pose source (a skinned or morph-animated glTF, sampled at its own rate or
/// 30 fps) with npt-core's sampler; a file without animation gives one frame.
pub fn load_sequence(path: &Path) -> Result<Sequence, String> {
    let seq = load_pose_sequence(path, &SequenceOptions::default())
        .map_err(|e| crate::worker::chain(&e))?;
    if seq.frames.is_empty() {
        return Err(format!("{}: no frames", path.display()));
    }
    let name = seq.name.clone().unwrap_or_else(|| {
        path.file_name().map_or_else(
            || path.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        )
    });
    Ok(Sequence {
        name,
        frames: seq.frames,
        triangles: seq.triangles,
        // Single-frame sources report 0 fps.
        fps: if seq.fps > 0.0 { seq.fps } else { 30.0 },
        up: UpAxis::of_file(path),
    })
}

/// A built-in animation: a kit body moving through `poses` in turn, `steps` frames between
/// neighbouring poses (axis-angle vectors blended linearly, which is smooth enough between the
/// kit's moderate poses), looping back to the first pose.
pub fn kit_pose_walk(
    kit: &Kit,
    body: usize,
    poses: &[PoseRef],
    steps: usize,
    fps: f32,
) -> Result<Sequence, String> {
    let steps = steps.max(1);
    let params = poses
        .iter()
        .map(|&p| kit.pose_parameters(p).map(|(r, t)| (r.to_vec(), t)))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| e.to_string())?;
    if params.is_empty() {
        return Err("a pose walk needs at least one pose".into());
    }
    let mut frames = Vec::with_capacity(params.len() * steps);
    for k in 0..params.len() {
        let (ra, ta) = &params[k];
        let (rb, tb) = &params[(k + 1) % params.len()];
        for s in 0..steps {
            let w = s as f32 / steps as f32;
            let rot: Vec<[f32; 3]> = ra
                .iter()
                .zip(rb)
                .map(|(a, b)| [0, 1, 2].map(|i| a[i] + (b[i] - a[i]) * w))
                .collect();
            let tr = [0, 1, 2].map(|i| ta[i] + (tb[i] - ta[i]) * w);
            let mesh = kit.posed_with(body, &rot, tr).map_err(|e| e.to_string())?;
            frames.push(mesh.positions);
        }
    }
    Ok(Sequence {
        name: format!("kit body {body}, {} poses", poses.len()),
        frames,
        triangles: kit.triangles().to_vec(),
        fps,
        up: UpAxis::Z,
    })
}

/// Playback position and the transferred frames of one sequence.
#[derive(Debug)]
pub struct Animation {
    pub sequence: Sequence,
    pub frame: usize,
    pub playing: bool,
    /// Time into the current frame.
    clock: Duration,
    /// Transferred result per frame; filled in by the background batch.
    pub results: Vec<Option<Posed>>,
    /// Id of the batch job whose frames are accepted.
    pub batch: Option<u64>,
    /// The route the batch's results took.
    pub route: Option<npt_runtime::Route>,
}

impl Animation {
    pub fn new(sequence: Sequence) -> Self {
        let n = sequence.frames.len();
        Self {
            sequence,
            frame: 0,
            playing: false,
            clock: Duration::ZERO,
            results: vec![None; n],
            batch: None,
            route: None,
        }
    }

    pub fn len(&self) -> usize {
        self.sequence.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.sequence.frames.is_empty()
    }

    pub fn done(&self) -> usize {
        self.results.iter().filter(|r| r.is_some()).count()
    }

    /// Advances playback by `dt`; true when the frame changed.
    pub fn tick(&mut self, dt: Duration) -> bool {
        if !self.playing || self.len() < 2 {
            return false;
        }
        let period = Duration::from_secs_f32(1.0 / self.sequence.fps.clamp(1.0, 240.0));
        self.clock += dt;
        let mut changed = false;
        while self.clock >= period {
            self.clock -= period;
            self.frame = (self.frame + 1) % self.len();
            changed = true;
        }
        changed
    }

    pub fn set_frame(&mut self, frame: usize) {
        self.frame = frame.min(self.len().saturating_sub(1));
        self.clock = Duration::ZERO;
    }

    /// Forgets every transferred frame (the identity or a setting changed).
    pub fn clear_results(&mut self) {
        self.results.iter_mut().for_each(|r| *r = None);
        self.batch = None;
        self.route = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seq(n: usize) -> Sequence {
        Sequence {
            name: "t".into(),
            frames: (0..n).map(|i| vec![Vec3::splat(i as f32); 3]).collect(),
            triangles: vec![[0, 1, 2]],
            fps: 10.0,
            up: UpAxis::Z,
        }
    }

    #[test]
    fn playback_advances_and_wraps() {
        let mut a = Animation::new(seq(3));
        assert!(!a.tick(Duration::from_secs(1)), "paused");
        a.playing = true;
        assert!(a.tick(Duration::from_millis(250)));
        assert_eq!(a.frame, 2);
        assert!(a.tick(Duration::from_millis(100)));
        assert_eq!(a.frame, 0);
        a.set_frame(99);
        assert_eq!(a.frame, 2);
    }

    #[test]
    fn results_track_progress() {
        let mut a = Animation::new(seq(4));
        a.results[1] = Some(Posed {
            positions: vec![],
            raw_edge_distortion: None,
        });
        assert_eq!(a.done(), 1);
        a.clear_results();
        assert_eq!(a.done(), 0);
    }
}
