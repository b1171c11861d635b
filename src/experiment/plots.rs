//! PNG figures of an experiment: interactions-to-success against L (the paper's "regret"
//! figure), NN-only vs CPP regret against L ("nn-vs-cpp"), and histograms of motion/max of the
//! training data ("door-hists").

use plotters::prelude::*;
use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("plotting {path}: {detail}")]
    Draw { path: String, detail: String },
}

fn err(path: &Path, e: impl std::fmt::Display) -> PlotError {
    PlotError::Draw { path: path.display().to_string(), detail: e.to_string() }
}

fn ensure_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        if plotters::style::register_font("sans-serif", FontStyle::Normal, epaint_default_fonts::UBUNTU_LIGHT).is_err() {
            tracing::warn!("cannot register the plot font: figures fall back to plotters' default");
        }
    });
}

/// A line with a quartile band: (x, median, q25, q75).
pub struct Series {
    pub label: String,
    pub colour: RGBColor,
    pub points: Vec<(f64, f64, f64, f64)>,
    /// Drawn as a constant across the x range (baselines).
    pub constant: bool,
}

fn save(path: &Path, buf: &[u8], w: u32, h: u32) -> Result<(), PlotError> {
    let img = crate::render::RgbImage { width: w, height: h, data: buf.to_vec() };
    img.save_png(path).map_err(|e| err(path, e))
}

/// Median lines with 25–75 % bands against L.
pub fn bands(path: &Path, title: &str, y_label: &str, y_max: f64, series: &[Series]) -> Result<(), PlotError> {
    bands_x(path, title, "L (training mechanisms)", y_label, y_max, series)
}

/// [`bands`] against any x.
pub fn bands_x(path: &Path, title: &str, x_label: &str, y_label: &str, y_max: f64, series: &[Series]) -> Result<(), PlotError> {
    ensure_font();
    let (w, h) = (900u32, 560u32);
    let mut buf = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(path, e))?;
        let x_max = series.iter().flat_map(|s| s.points.iter().map(|p| p.0)).fold(10.0, f64::max) * 1.05;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(16)
            .x_label_area_size(40)
            .y_label_area_size(56)
            .build_cartesian_2d(0.0..x_max, 0.0..y_max)
            .map_err(|e| err(path, e))?;
        chart.configure_mesh().x_desc(x_label).y_desc(y_label).label_style(("sans-serif", 14)).draw().map_err(|e| err(path, e))?;
        for s in series {
            let pts: Vec<(f64, f64, f64, f64)> = if s.constant {
                s.points.first().map(|p| vec![(0.0, p.1, p.2, p.3), (x_max, p.1, p.2, p.3)]).unwrap_or_default()
            } else {
                s.points.clone()
            };
            let c = s.colour;
            let band: Vec<(f64, f64)> = pts.iter().map(|p| (p.0, p.3)).chain(pts.iter().rev().map(|p| (p.0, p.2))).collect();
            chart.draw_series(std::iter::once(Polygon::new(band, c.mix(0.18)))).map_err(|e| err(path, e))?;
            let style = if s.constant { ShapeStyle::from(&c).stroke_width(2) } else { ShapeStyle::from(&c).stroke_width(3) };
            chart
                .draw_series(LineSeries::new(pts.iter().map(|p| (p.0, p.1)), style))
                .map_err(|e| err(path, e))?
                .label(s.label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], ShapeStyle::from(&c).stroke_width(3)));
            if !s.constant {
                chart.draw_series(pts.iter().map(|p| Circle::new((p.0, p.1), 4, c.filled()))).map_err(|e| err(path, e))?;
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|e| err(path, e))?;
        root.present().map_err(|e| err(path, e))?;
    }
    save(path, &buf, w, h)
}

/// Side-by-side histograms (20 bins over [0, 1.2]) of motion/max.
pub fn histograms(path: &Path, title: &str, panels: &[(String, Vec<f64>)]) -> Result<(), PlotError> {
    ensure_font();
    let (w, h) = (500 * panels.len().max(1) as u32, 420u32);
    let mut buf = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(path, e))?;
        let root = root.titled(title, ("sans-serif", 22)).map_err(|e| err(path, e))?;
        let areas = root.split_evenly((1, panels.len().max(1)));
        for (area, (label, values)) in areas.iter().zip(panels) {
            let bins = 20usize;
            let (lo, hi) = (0.0, 1.2);
            let mut counts = vec![0usize; bins];
            for v in values {
                let b = (((v - lo) / (hi - lo)) * bins as f64).floor().clamp(0.0, bins as f64 - 1.0) as usize;
                counts[b] += 1;
            }
            let total = values.len().max(1) as f64;
            let y_max = counts.iter().map(|&c| c as f64 / total).fold(0.05, f64::max) * 1.1;
            let mut chart = ChartBuilder::on(area)
                .caption(label, ("sans-serif", 16))
                .margin(12)
                .x_label_area_size(36)
                .y_label_area_size(48)
                .build_cartesian_2d(lo..hi, 0.0..y_max)
                .map_err(|e| err(path, e))?;
            chart
                .configure_mesh()
                .x_desc("net motion / max")
                .y_desc("fraction")
                .label_style(("sans-serif", 13))
                .draw()
                .map_err(|e| err(path, e))?;
            let wdt = (hi - lo) / bins as f64;
            chart
                .draw_series(counts.iter().enumerate().map(|(i, &c)| {
                    let x0 = lo + i as f64 * wdt;
                    Rectangle::new([(x0, 0.0), (x0 + wdt * 0.92, c as f64 / total)], RGBColor(60, 110, 200).filled())
                }))
                .map_err(|e| err(path, e))?;
        }
        root.present().map_err(|e| err(path, e))?;
    }
    save(path, &buf, w, h)
}
