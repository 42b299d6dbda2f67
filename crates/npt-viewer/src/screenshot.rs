//! Window screenshots: egui asks the integration for the rendered frame (eframe's window or
//! kittest's headless renderer), and the image comes back through a callback we turn into a PNG.

use crate::app::Level;
use egui::ColorImage;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{self, Receiver, Sender};
use std::sync::Arc;

type Shot = (PathBuf, Arc<ColorImage>);

pub struct Screenshots {
    /// `--screenshot PATH`: taken once the first result is on screen, then the window closes.
    auto: Option<PathBuf>,
    auto_requested: bool,
    tx: Sender<Shot>,
    rx: Receiver<Shot>,
    count: usize,
    /// Paths written so far (newest last).
    pub saved: Vec<PathBuf>,
}

#[derive(Debug, thiserror::Error)]
pub enum ScreenshotError {
    #[error("screenshot has a bad size {0}x{1}")]
    Size(usize, usize),
    #[error("cannot write {path}")]
    Write {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
}

impl Screenshots {
    pub fn new(auto: Option<PathBuf>) -> Self {
        let (tx, rx) = mpsc::channel();
        Self {
            auto,
            auto_requested: false,
            tx,
            rx,
            count: 0,
            saved: Vec::new(),
        }
    }

    /// The next free `npt-viewer-N.png` in the working directory (the button needs no dialog, so it
    /// works without a desktop portal).
    pub fn next_path(&mut self) -> PathBuf {
        loop {
            self.count += 1;
            let p = PathBuf::from(format!("npt-viewer-{}.png", self.count));
            if !p.exists() {
                return p;
            }
        }
    }

    pub fn request(&mut self, ctx: &egui::Context, path: PathBuf) {
        let tx = self.tx.clone();
        let wake = ctx.clone();
        ctx.request_screenshot(move |image| {
            let _ = tx.send((path, image));
            wake.request_repaint();
        });
    }

    /// Saves finished screenshots; starts the automatic one when `ready`. Returns messages to show.
    pub fn poll(&mut self, ctx: &egui::Context, ready: bool) -> Vec<(Level, String)> {
        let mut out = Vec::new();
        if let (Some(p), false) = (self.auto.clone(), self.auto_requested) {
            if ready {
                self.auto_requested = true;
                self.request(ctx, p);
            } else {
                // Keep frames coming until the result has been on screen for a few of them.
                ctx.request_repaint_after(std::time::Duration::from_millis(30));
            }
        }
        while let Ok((path, image)) = self.rx.try_recv() {
            match save_png(&image, &path) {
                Ok(()) => {
                    out.push((
                        Level::Info,
                        format!("screenshot saved to {}", path.display()),
                    ));
                    self.saved.push(path.clone());
                }
                Err(e) => out.push((Level::Error, crate::worker::chain(&e))),
            }
            if self.auto.as_deref() == Some(path.as_path()) {
                ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            }
        }
        out
    }
}

pub fn save_png(image: &ColorImage, path: &Path) -> Result<(), ScreenshotError> {
    let [w, h] = image.size;
    let bytes: Vec<u8> = image
        .pixels
        .iter()
        .flat_map(|c| c.to_srgba_unmultiplied())
        .collect();
    let img =
        image::RgbaImage::from_raw(w as u32, h as u32, bytes).ok_or(ScreenshotError::Size(w, h))?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        // A missing folder surfaces as the write error below.
        let _ = std::fs::create_dir_all(dir);
    }
    img.save(path).map_err(|source| ScreenshotError::Write {
        path: path.to_path_buf(),
        source,
    })
}
