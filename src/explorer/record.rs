//! Session recordings: the headless explorer's frames as an animated GIF (the `gif` crate's
//! NeuQuant quantiser, one palette per frame), half size to keep files small.

use crate::raster::RgbImage;
use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("cannot write the recording {path}: {detail}")]
    Write { path: String, detail: String },
    #[error("the recording has no frames")]
    Empty,
}

/// Frames collected while the episode plays.
#[derive(Default)]
pub struct Recording {
    frames: Vec<RgbImage>,
}

impl Recording {
    /// Keeps a frame, halved in each direction (2 × 2 box filter).
    pub fn push(&mut self, full: &RgbImage) {
        self.frames.push(half(full));
    }

    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Writes the GIF atomically, `delay_cs` hundredths of a second per frame (the last frame
    /// is held for two seconds).
    pub fn save_gif(&self, path: &Path, delay_cs: u16) -> Result<(), RecordError> {
        let first = self.frames.first().ok_or(RecordError::Empty)?;
        let (w, h) = (first.width as u16, first.height as u16);
        // Everything that can fail here is a write of `path`: one error that names it.
        let written = crate::fsutil::write_atomic_with(path, |tmp| -> std::io::Result<()> {
            let file = std::fs::File::create(tmp)?;
            let mut encoder = gif::Encoder::new(std::io::BufWriter::new(file), w, h, &[]).map_err(std::io::Error::other)?;
            encoder.set_repeat(gif::Repeat::Infinite).map_err(std::io::Error::other)?;
            for (i, img) in self.frames.iter().enumerate() {
                let mut frame = gif::Frame::from_rgb_speed(w, h, &img.data, 10);
                frame.delay = if i + 1 == self.frames.len() { 200 } else { delay_cs };
                encoder.write_frame(&frame).map_err(std::io::Error::other)?;
            }
            Ok(())
        });
        written.map_err(|e| RecordError::Write { path: path.display().to_string(), detail: e.to_string() })
    }
}

fn half(img: &RgbImage) -> RgbImage {
    let (w, h) = (img.width / 2, img.height / 2);
    let mut data = Vec::with_capacity((w * h * 3) as usize);
    for r in 0..h {
        for c in 0..w {
            for ch in 0..3 {
                let at = |dc: u32, dr: u32| img.data[(((2 * r + dr) * img.width + 2 * c + dc) * 3) as usize + ch] as u32;
                data.push(((at(0, 0) + at(1, 0) + at(0, 1) + at(1, 1) + 2) / 4) as u8);
            }
        }
    }
    RgbImage { width: w, height: h, data }
}

/// Recording the window (key R, or `explore --record FILE` from the start): a screenshot of
/// the primary window every few frames, saved as a GIF when recording stops (R again, or the
/// episode's end when started by `--record`).
#[derive(bevy::prelude::Resource, Default)]
pub struct WindowRecorder {
    pub active: bool,
    /// Where to save; None: screenshots/session-DOMAIN-SEED.gif.
    pub path: Option<std::path::PathBuf>,
    /// Stop (and save) when the episode ends.
    pub until_episode_end: bool,
    frames: std::sync::Arc<std::sync::Mutex<Recording>>,
    tick: u32,
}

/// Frames between two captures: window screenshots are expensive on a software renderer.
const CAPTURE_EVERY: u32 = 4;

impl WindowRecorder {
    /// Recording from the start until the episode ends, into `path`.
    pub fn until_episode_end(path: std::path::PathBuf) -> Self {
        let mut r = WindowRecorder { path: Some(path), until_episode_end: true, ..Default::default() };
        r.start();
        r
    }

    pub fn start(&mut self) {
        self.active = true;
        self.tick = 0;
        if let Ok(mut f) = self.frames.lock() {
            *f = Recording::default();
        }
    }

    /// Whether to capture this frame.
    pub fn tick(&mut self) -> bool {
        self.tick += 1;
        self.active && self.tick.is_multiple_of(CAPTURE_EVERY)
    }

    /// The sink a screenshot observer pushes into.
    pub fn sink(&self) -> std::sync::Arc<std::sync::Mutex<Recording>> {
        self.frames.clone()
    }

    /// Stops and writes the GIF (4 captures ≈ one real-time frame group at the window's pace).
    pub fn stop(&mut self, default_path: &Path) -> Result<std::path::PathBuf, RecordError> {
        self.active = false;
        self.until_episode_end = false;
        let path = self.path.take().unwrap_or_else(|| default_path.to_path_buf());
        let frames = std::mem::take(&mut *self.frames.lock().unwrap_or_else(|p| p.into_inner()));
        frames.save_gif(&path, 12)?;
        Ok(path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recording_round_trips_through_a_gif_file() {
        let mut rec = Recording::default();
        assert!(matches!(rec.save_gif(Path::new("/nonexistent/x.gif"), 5), Err(RecordError::Empty)));
        for k in 0..3u8 {
            let data = (0..8 * 6).flat_map(|i| [k * 80, (i % 8) as u8 * 30, 200]).collect();
            rec.push(&RgbImage { width: 8, height: 6, data });
        }
        let path = std::env::temp_dir().join(format!("articulate-rec-{}.gif", std::process::id()));
        rec.save_gif(&path, 5).unwrap();
        let mut decoder = gif::DecodeOptions::new().read_info(std::fs::File::open(&path).unwrap()).unwrap();
        let (mut frames, mut size) = (0, (0, 0));
        while let Some(f) = decoder.read_next_frame().unwrap() {
            frames += 1;
            size = (f.width, f.height);
        }
        assert_eq!((frames, size), (3, (4, 3)), "three half-size frames");
        std::fs::remove_file(&path).unwrap();
        assert!(rec.save_gif(Path::new("/dev/null/x.gif"), 5).is_err(), "an unwritable path is an error");
    }
}
