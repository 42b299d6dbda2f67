//! Drag-and-drop of mesh files: the viewport under the pointer decides which input it becomes.

use crate::app::{ViewerApp, IDENTITY, POSE};
use crate::inputs::Slot;

/// The input slot of the viewport at `pos`, if it is the pose or identity viewport.
pub fn slot_at(app: &ViewerApp, pos: egui::Pos2) -> Option<Slot> {
    let v = app.layout().viewports;
    if v[POSE].contains(pos) {
        Some(Slot::Pose)
    } else if v[IDENTITY].contains(pos) {
        Some(Slot::Identity)
    } else {
        None
    }
}

pub fn handle_dropped_files(app: &mut ViewerApp, ctx: &egui::Context) {
    let (files, pos) = ctx.input(|i| {
        (
            i.raw.dropped_files.clone(),
            i.pointer.latest_pos().or(i.pointer.hover_pos()),
        )
    });
    if files.is_empty() {
        return;
    }
    let target = pos.and_then(|p| slot_at(app, p));
    for (k, f) in files.iter().enumerate() {
        let path = f.path().to_path_buf();
        // Off a viewport (or no pointer position, as with some X11 drags): two files fill pose
        // then identity; one file goes to the empty slot, else the pose.
        let slot = target.unwrap_or(match (k, files.len()) {
            (0, 2) => Slot::Pose,
            (1, 2) => Slot::Identity,
            _ if app.identity.is_none() && app.pose.is_some() => Slot::Identity,
            _ => Slot::Pose,
        });
        app.loader.load_mesh(slot, path);
    }
}
