//! `--progress bar|json|none` of `npt transfer` and `npt batch`: a bar for people on a terminal,
//! or one JSON object per line on stderr for programs (the Blender add-on, render farms,
//! pipelines), with no terminal needed. docs/REPORTS.md has the schema of the lines.

use indicatif::{ProgressBar, ProgressStyle};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The version of the JSON lines' schema (`"npt_progress"` in every line). Raised only when a
/// field changes meaning or goes; new fields and stages may be added within a version.
pub const PROGRESS_VERSION: u32 = 1;

/// How progress is shown.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ProgressMode {
    /// A bar on stderr, drawn only when stderr is a terminal.
    Bar,
    /// One JSON object per line on stderr (docs/REPORTS.md), written and flushed as each stage
    /// begins and after every network batch, whether or not stderr is a terminal.
    Json,
    /// Nothing (messages, warnings and errors are printed as always).
    None,
}

/// `--progress`, shared by `transfer` and `batch`.
#[derive(clap::Args, Debug, Clone)]
pub struct ProgressArgs {
    /// How progress is shown: `bar` (the default: a bar, drawn only when stderr is a terminal),
    /// `json` (one JSON object per line on stderr, no terminal needed: stage, item i of n, frame
    /// i of n, elapsed seconds; schema in docs/REPORTS.md; lines that do not start with `{` are
    /// npt's usual messages) or `none`.
    #[arg(long, value_enum, default_value = "bar", value_name = "bar|json|none")]
    pub progress: ProgressMode,
}

/// What a progress line says is happening; the names are the `"stage"` field's values.
#[derive(serde::Serialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// The identity mesh, the weights and the backend are being loaded.
    Open,
    /// An item's pose source is being read.
    Read,
    /// An item's frames are being transferred: `frame` of `frames` done.
    Transfer,
    /// An item's results are being written.
    Write,
    /// An item has ended: `status` ok, skipped or failed (`batch`; `transfer` ends with `end`).
    ItemEnd,
    /// The command has ended: `status` ok or failed (then `error`). The last line.
    End,
}

/// The fields of one progress line besides those every line has; `None` fields are left out.
#[derive(serde::Serialize, Default, Debug)]
pub struct Event<'a> {
    /// Which item (1-based) of `items` the line is about.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub item: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub items: Option<usize>,
    /// The item's pose source.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub input: Option<&'a Path>,
    /// Frames of the item transferred so far, of `frames`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frame: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frames: Option<usize>,
    /// `item_end`: ok, skipped or failed; `end`: ok or failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub status: Option<&'a str>,
    /// Why an item or the command failed, or an item was skipped.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Files written for an item (`item_end`, and `end` of `transfer`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outputs: Option<&'a [PathBuf]>,
}

/// One line as written: the fields every line has, then the event's.
#[derive(serde::Serialize)]
struct Line<'a> {
    npt_progress: u32,
    command: &'a str,
    stage: Stage,
    elapsed_s: f64,
    #[serde(flatten)]
    event: &'a Event<'a>,
}

/// A command's progress: the bar (hidden unless `--progress bar` and a terminal) and the JSON
/// lines (`--progress json` only).
pub struct Progress {
    mode: ProgressMode,
    command: &'static str,
    started: Instant,
    bar: ProgressBar,
}

impl Progress {
    /// Progress of `command` (`"transfer"`, `"batch"`), its elapsed time counted from `started`.
    pub fn new(mode: ProgressMode, command: &'static str, started: Instant) -> Self {
        Self {
            mode,
            command,
            started,
            bar: ProgressBar::hidden(),
        }
    }

    /// Shows a bar of `len` steps drawn with `template` (indicatif's), in `bar` mode only; it
    /// replaces the one shown before. indicatif draws it only when stderr is a terminal.
    pub fn show_bar(&mut self, len: usize, template: &str) {
        if self.mode != ProgressMode::Bar {
            return;
        }
        self.bar.finish_and_clear();
        self.bar = ProgressBar::new(len as u64).with_style(
            ProgressStyle::with_template(template).unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
    }

    /// The bar (hidden in `json` and `none` mode: its methods then do nothing).
    pub fn bar(&self) -> &ProgressBar {
        &self.bar
    }

    /// Prints what `f` prints without the bar drawn over it.
    pub fn suspend<R>(&self, f: impl FnOnce() -> R) -> R {
        self.bar.suspend(f)
    }

    /// Writes one JSON line for `stage` (in `json` mode; nothing otherwise). The line is written
    /// whole and flushed: a reader sees it at once, and never half of it.
    pub fn emit(&self, stage: Stage, event: &Event<'_>) {
        if self.mode != ProgressMode::Json {
            return;
        }
        // Milliseconds: finer is noise for a progress display.
        let elapsed_s = (self.started.elapsed().as_secs_f64() * 1e3).round() / 1e3;
        let line = Line {
            npt_progress: PROGRESS_VERSION,
            command: self.command,
            stage,
            elapsed_s,
            event,
        };
        let Ok(mut text) = serde_json::to_string(&line) else {
            return;
        };
        text.push('\n');
        let mut err = std::io::stderr().lock();
        // Progress is never worth failing a transfer for (a closed stderr, a full pipe's error).
        let _ = err.write_all(text.as_bytes());
        let _ = err.flush();
    }

    /// The last line: `end` with the command's status (and error).
    pub fn end(&self, result: &anyhow::Result<()>, outputs: Option<&[PathBuf]>) {
        self.bar.finish_and_clear();
        let event = match result {
            Ok(()) => Event {
                status: Some("ok"),
                outputs,
                ..Event::default()
            },
            Err(e) => Event {
                status: Some("failed"),
                error: Some(format!("{e:#}")),
                ..Event::default()
            },
        };
        self.emit(Stage::End, &event);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_has_the_common_fields_then_the_events_and_leaves_out_what_is_unknown() {
        let event = Event {
            item: Some(1),
            items: Some(2),
            frame: Some(3),
            frames: Some(97),
            ..Event::default()
        };
        let line = Line {
            npt_progress: PROGRESS_VERSION,
            command: "transfer",
            stage: Stage::Transfer,
            elapsed_s: 1.5,
            event: &event,
        };
        let text = serde_json::to_string(&line).unwrap();
        assert_eq!(
            text,
            r#"{"npt_progress":1,"command":"transfer","stage":"transfer","elapsed_s":1.5,"item":1,"items":2,"frame":3,"frames":97}"#
        );
        let item_end = serde_json::to_value(Stage::ItemEnd).unwrap();
        assert_eq!(item_end, "item_end");
    }
}
