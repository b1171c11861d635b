//! RGB images as plain bytes: what the renderer produces, the dataset stores and the network
//! reads. A bottom-layer type, so training code never depends on the bevy renderer.

use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum RasterError {
    #[error("cannot write image {path}: {cause}")]
    Write { path: String, cause: image::ImageError },
}

/// An RGB image, row-major, 3 bytes per pixel.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u8>,
}

impl RgbImage {
    pub fn pixel(&self, col: u32, row: u32) -> [u8; 3] {
        let i = ((row * self.width + col) * 3) as usize;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }

    /// Rows [r0, r1) and columns [c0, c1).
    pub fn crop(&self, rows: [u32; 2], cols: [u32; 2]) -> RgbImage {
        let (w, h) = (cols[1] - cols[0], rows[1] - rows[0]);
        let mut data = Vec::with_capacity((w * h * 3) as usize);
        for r in rows[0]..rows[1] {
            let start = ((r * self.width + cols[0]) * 3) as usize;
            data.extend_from_slice(&self.data[start..start + (w * 3) as usize]);
        }
        RgbImage { width: w, height: h, data }
    }

    /// Nearest-neighbour enlargement (for display).
    pub fn scaled(&self, factor: u32) -> RgbImage {
        let (w, h) = (self.width * factor, self.height * factor);
        let mut data = Vec::with_capacity((w * h * 3) as usize);
        for r in 0..h {
            for c in 0..w {
                data.extend_from_slice(&self.pixel(c / factor, r / factor));
            }
        }
        RgbImage { width: w, height: h, data }
    }

    /// Writes a PNG atomically (temp file + rename).
    pub fn save_png(&self, path: &Path) -> Result<(), RasterError> {
        crate::fsutil::write_atomic_with(path, |tmp| {
            image::save_buffer_with_format(
                tmp,
                &self.data,
                self.width,
                self.height,
                image::ExtendedColorType::Rgb8,
                image::ImageFormat::Png,
            )
        })
        .map_err(|cause| RasterError::Write { path: path.display().to_string(), cause })
    }
}
