//! How context images (and the explorer's 3D view) are drawn: the reference's flat palette
//! (the default, pixel-exact to the spec) or a named realistic style — lit, shadowed, textured,
//! antialiased — optionally randomised per mechanism (domain randomisation, issue #28).

use super::{ConfigError, check_interval, invalid};
use serde::{Deserialize, Serialize};

/// Which renderer draws a scene.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum RenderStyle {
    /// §3.1: flat palette colours, unlit, no antialiasing (the reference's TinyRenderer).
    #[default]
    Reference,
    /// A key light with shadows, ambient fill, procedural textures, MSAA.
    Realistic,
}

impl RenderStyle {
    pub fn name(self) -> &'static str {
        match self {
            RenderStyle::Reference => "reference",
            RenderStyle::Realistic => "realistic",
        }
    }
}

/// `[render]`: the style and, for the realistic style, its fixed settings and randomisation.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct RenderConfig {
    pub style: RenderStyle,
    /// Samples per pixel of the realistic style (1 or 4).
    pub msaa: u32,
    /// Side of the key light's shadow map, texels (one cascade).
    pub shadow_map: u32,
    /// Side of each procedural texture, texels.
    pub texture_size: u32,
    /// Domain randomisation, drawn from the mechanism's seed; none: every mechanism gets the
    /// one fixed realistic look (the reference's colours, lit and textured).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub randomise: Option<Randomise>,
}

impl Default for RenderConfig {
    fn default() -> Self {
        Self { style: RenderStyle::Reference, msaa: 4, shadow_map: 512, texture_size: 64, randomise: None }
    }
}

/// `[render.randomise]`: the ranges one image's look is drawn from (uniform in each).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct Randomise {
    /// Salt: the same mechanism under another draw of the look.
    pub seed: u64,
    /// Key light's direction: azimuth about the board's normal (0: from the camera's side,
    /// positive: from world +x) and elevation above the horizontal, degrees.
    pub light_azimuth_deg: [f64; 2],
    pub light_elevation_deg: [f64; 2],
    /// Key light's illuminance (lux, at bevy's default exposure) and colour temperature (K).
    pub light_lux: [f64; 2],
    pub colour_temperature_k: [f64; 2],
    /// Ambient fill brightness (bevy's cd/m² scale).
    pub ambient: [f64; 2],
    /// Camera pose jitter around the reference: up to this far along each axis (m) and this
    /// many degrees of yaw, pitch and roll.
    pub camera_shift_m: f64,
    pub camera_turn_deg: f64,
    /// Board, base, track, plate and handle colours and finishes drawn independently of the
    /// mechanism's kind (so colour is no longer the label).
    pub colours: bool,
    /// Background (wall and floor) colours drawn too.
    pub background: bool,
    /// How many static distractor objects sit on the board, [min, max].
    pub distractors: [u32; 2],
    /// Visible by construction (#34): the least CIE76 colour difference ΔE*ab (CIELAB, D65) of
    /// the drawn base colours between each moving part and the board and between a handle and
    /// what is behind it (`look::VISIBLE_PAIRS`, every kind's pairs on every look, so colours
    /// stay kind-free); a colour below it is drawn again. 0: no floor, the looks before #34.
    pub min_delta_e: f64,
}

impl Randomise {
    /// The ranges of #28 exactly: no contrast floor (checkpoints from before #34 were drawn so).
    pub fn without_contrast_floor() -> Self {
        Self { min_delta_e: 0.0, ..Self::default() }
    }

    /// Draw `k` of the look (`training.looks`): the same ranges under another salt; draw 0 is
    /// this one. The salts of different draws are spread by an odd constant (a golden-ratio
    /// step), so that draws of one seed never meet the draws of a neighbouring seed.
    pub fn draw(&self, k: usize) -> Self {
        Self { seed: self.seed.wrapping_add((k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)), ..self.clone() }
    }
}

impl Default for Randomise {
    fn default() -> Self {
        Self {
            seed: 0,
            light_azimuth_deg: [-60.0, 60.0],
            light_elevation_deg: [15.0, 65.0],
            light_lux: [2500.0, 7000.0],
            colour_temperature_k: [2700.0, 7500.0],
            ambient: [150.0, 600.0],
            camera_shift_m: 0.02,
            camera_turn_deg: 2.0,
            colours: true,
            background: true,
            distractors: [0, 2],
            min_delta_e: 25.0,
        }
    }
}

impl RenderConfig {
    /// The render settings of look draw `k` (`Randomise::draw`; a fixed look has draw 0 only).
    pub fn draw(&self, k: usize) -> Self {
        Self { randomise: self.randomise.as_ref().map(|r| r.draw(k)), ..self.clone() }
    }

    /// A short name for tables and the priors' manifest: `reference`, `realistic` or
    /// `realistic-randomised` (`…-custom` when the ranges are not the defaults).
    pub fn label(&self) -> String {
        match (&self.style, &self.randomise) {
            (RenderStyle::Reference, _) => "reference".into(),
            (RenderStyle::Realistic, None) => "realistic".into(),
            (RenderStyle::Realistic, Some(r)) if *r == Randomise::default() => "realistic-randomised".into(),
            (RenderStyle::Realistic, Some(r)) if *r == Randomise::without_contrast_floor() => {
                "realistic-randomised-no-contrast-floor".into()
            }
            (RenderStyle::Realistic, Some(_)) => "realistic-randomised-custom".into(),
        }
    }

    pub(super) fn validate(&self) -> Result<(), ConfigError> {
        if ![1, 4].contains(&self.msaa) {
            return Err(invalid("render.msaa", self.msaa, "must be 1 or 4"));
        }
        if !(64..=4096).contains(&self.shadow_map) {
            return Err(invalid("render.shadow_map", self.shadow_map, "must be 64 … 4096"));
        }
        if !(4..=1024).contains(&self.texture_size) {
            return Err(invalid("render.texture_size", self.texture_size, "must be 4 … 1024"));
        }
        let Some(r) = &self.randomise else { return Ok(()) };
        if self.style != RenderStyle::Realistic {
            return Err(invalid("render.randomise", "{ … }", "needs style = \"realistic\""));
        }
        let closed = |field, b: [f64; 2]| {
            if b[0] == b[1] && b[0].is_finite() { Ok(()) } else { check_interval(field, b) }
        };
        closed("render.randomise.light_azimuth_deg", r.light_azimuth_deg)?;
        closed("render.randomise.light_elevation_deg", r.light_elevation_deg)?;
        if !(r.light_elevation_deg[0] > 0.0 && r.light_elevation_deg[1] < 90.0) {
            return Err(invalid("render.randomise.light_elevation_deg", format!("{:?}", r.light_elevation_deg), "must lie in (0, 90)"));
        }
        closed("render.randomise.light_lux", r.light_lux)?;
        closed("render.randomise.colour_temperature_k", r.colour_temperature_k)?;
        if !(r.colour_temperature_k[0] >= 1000.0 && r.colour_temperature_k[1] <= 40000.0) {
            return Err(invalid(
                "render.randomise.colour_temperature_k",
                format!("{:?}", r.colour_temperature_k),
                "must lie in 1000 … 40000 K",
            ));
        }
        closed("render.randomise.ambient", r.ambient)?;
        if r.light_lux[0] < 0.0 || r.ambient[0] < 0.0 {
            return Err(invalid("render.randomise.light_lux / ambient", r.light_lux[0].min(r.ambient[0]), "must be ≥ 0"));
        }
        if !(r.camera_shift_m.is_finite() && (0.0..=0.1).contains(&r.camera_shift_m)) {
            return Err(invalid("render.randomise.camera_shift_m", r.camera_shift_m, "must be 0 … 0.1 m"));
        }
        if !(r.camera_turn_deg.is_finite() && (0.0..=10.0).contains(&r.camera_turn_deg)) {
            return Err(invalid("render.randomise.camera_turn_deg", r.camera_turn_deg, "must be 0 … 10 degrees"));
        }
        if !(r.min_delta_e.is_finite() && (0.0..=50.0).contains(&r.min_delta_e)) {
            return Err(invalid("render.randomise.min_delta_e", r.min_delta_e, "must be 0 … 50 (CIE76 ΔE*ab; 0: no floor)"));
        }
        if r.distractors[0] > r.distractors[1] || r.distractors[1] > 4 {
            return Err(invalid("render.randomise.distractors", format!("{:?}", r.distractors), "must be [min, max] with min ≤ max ≤ 4"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use crate::config::{Config, ConfigError, RenderStyle};

    fn parse(text: &str) -> Result<Config, ConfigError> {
        Config::from_toml_str(text, "test.toml")
    }

    #[test]
    fn render_sections_parse_and_bad_ones_name_their_field() {
        let c = parse("[render]\nstyle = \"realistic\"\nrandomise = { light_lux = [1000.0, 2000.0] }").unwrap();
        assert_eq!(c.render.style, RenderStyle::Realistic);
        let r = c.render.randomise.as_ref().unwrap();
        assert_eq!((r.light_lux, r.distractors), ([1000.0, 2000.0], [0, 2]), "unnamed ranges keep their defaults");
        assert_eq!(c.render.label(), "realistic-randomised-custom");
        assert_eq!(Config::default().render.label(), "reference");
        for (text, field) in [
            ("[render]\nrandomise = {}", "render.randomise"),
            ("[render]\nstyle = \"realistic\"\nmsaa = 2", "render.msaa"),
            ("[render]\nstyle = \"realistic\"\nrandomise = { light_elevation_deg = [10.0, 95.0] }", "render.randomise.light_elevation_deg"),
            ("[render]\nstyle = \"realistic\"\nrandomise = { distractors = [3, 1] }", "render.randomise.distractors"),
            ("[render]\nstyle = \"realistic\"\nrandomise = { camera_turn_deg = 45.0 }", "render.randomise.camera_turn_deg"),
        ] {
            match parse(text) {
                Err(ConfigError::Invalid { field: f, .. }) => assert_eq!(f, field, "{text}"),
                other => panic!("{text}: {other:?}"),
            }
        }
        assert!(matches!(parse("[render]\nstyle = \"photoreal\""), Err(ConfigError::Parse { .. })), "unknown style");
        assert!(matches!(parse("[render]\nstyle = \"realistic\"\nrandomise = { sky = true }"), Err(ConfigError::Parse { .. })));
    }
}
