//! The prior's dataset: mechanisms with one context image each, and their interactions, which
//! refer to their mechanism's image by index (never a copy per interaction).
//!
//! On disk: `dataset.json` (version, domain, collection settings, mechanisms) and
//! `arrays.safetensors` (images u8 [L, 118, 116, 3]; per interaction: mechanism i64, policy u8,
//! params f32 [N, 3] zero-padded, net_motion f32, steps i64; and, in datasets collected since
//! the displacement loss, displacement f32 [N, 3] — absent from older ones, which stay readable);
//! and, where `training.looks` rendered them, looks u8 [K − 1, L, 118, 116, 3].

use super::PriorError;
use super::store::{self, Array, Loaded};
use crate::action::PolicyType;
use crate::mechanism::{Mechanism, MechanismKind};
use crate::raster::RgbImage;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::Path;

pub const DATASET_VERSION: u32 = 1;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    pub mechanism: usize,
    pub policy: PolicyType,
    pub params: Vec<f64>,
    pub net_motion: f64,
    pub steps: usize,
    /// The handle's world displacement (m), when the dataset recorded it.
    pub displacement: Option<[f64; 3]>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Header {
    version: u32,
    domain: MechanismKind,
    image_rows: u32,
    image_cols: u32,
    mechanisms: Vec<Mechanism>,
    info: serde_json::Value,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    pub domain: MechanismKind,
    pub mechanisms: Vec<Mechanism>,
    /// One context image per mechanism.
    pub images: Vec<RgbImage>,
    /// `training.looks`' further draws of the look: `looks[k − 1][i]` is mechanism i under draw
    /// k (`RenderConfig::draw`); empty for one look per mechanism, as collected.
    pub looks: Vec<Vec<RgbImage>>,
    pub samples: Vec<Sample>,
    /// How the data was collected (strategy, seeds, config).
    pub info: serde_json::Value,
}

impl Dataset {
    pub fn new(domain: MechanismKind, info: serde_json::Value) -> Self {
        Dataset { domain, mechanisms: vec![], images: vec![], looks: vec![], samples: vec![], info }
    }

    /// Draws of the look each mechanism has: 1 + the further ones.
    pub fn look_count(&self) -> usize {
        1 + self.looks.len()
    }

    /// Mechanism `m` under look draw `k` (0: its collected image).
    pub fn image(&self, m: usize, k: usize) -> &RgbImage {
        if k == 0 { &self.images[m] } else { &self.looks[k - 1][m] }
    }

    /// Whether every interaction carries its handle displacement (needed by the displacement loss).
    pub fn has_displacements(&self) -> bool {
        self.samples.iter().all(|s| s.displacement.is_some())
    }

    /// The first `l` mechanisms with the first `m` interactions of each (§9.3).
    pub fn prefix(&self, l: usize, m: usize) -> Dataset {
        let l = l.min(self.mechanisms.len());
        let mut counts = vec![0usize; l];
        let samples = self
            .samples
            .iter()
            .filter(|s| {
                if s.mechanism >= l || counts[s.mechanism] >= m {
                    return false;
                }
                counts[s.mechanism] += 1;
                true
            })
            .cloned()
            .collect();
        Dataset {
            domain: self.domain,
            mechanisms: self.mechanisms[..l].to_vec(),
            images: self.images[..l].to_vec(),
            looks: self.looks.iter().map(|d| d[..l.min(d.len())].to_vec()).collect(),
            samples,
            info: self.info.clone(),
        }
    }

    /// This dataset's interactions followed by `other`'s, which must be on the same mechanisms
    /// in the same order (e.g. GP-UCB and Random data of the same seeds; each with its image).
    pub fn merged(mut self, other: Dataset) -> Result<Dataset, PriorError> {
        let err = |detail: String| PriorError::Dataset { path: "(merged datasets)".into(), detail };
        if other.domain != self.domain {
            return Err(err(format!("a {} dataset cannot be merged with a {} one", self.domain, other.domain)));
        }
        if other.mechanisms != self.mechanisms {
            let seeds = |d: &Dataset| d.mechanisms.iter().map(|m| m.seed).take(3).collect::<Vec<_>>();
            return Err(err(format!(
                "the datasets hold different mechanisms ({} from seeds {:?}…, {} from {:?}…): merge data of the same seeds",
                self.mechanisms.len(),
                seeds(&self),
                other.mechanisms.len(),
                seeds(&other)
            )));
        }
        if other.has_displacements() != self.has_displacements() {
            return Err(err("one dataset records displacements and the other does not".into()));
        }
        if other.looks != self.looks {
            return Err(err("the datasets hold different further looks of their mechanisms".into()));
        }
        self.samples.extend(other.samples);
        self.info = serde_json::json!({ "merged": [self.info, other.info] });
        Ok(self)
    }

    /// How the images were drawn, when the collection recorded it (since #28); a record that
    /// does not parse is an error, not a guess.
    pub fn render(&self) -> Result<Option<crate::config::RenderConfig>, serde_json::Error> {
        self.info.get("render").map(|r| serde_json::from_value(r.clone())).transpose()
    }

    pub fn save(&self, dir: &Path) -> Result<(), PriorError> {
        let err = |detail: String| PriorError::Dataset { path: dir.display().to_string(), detail };
        std::fs::create_dir_all(dir).map_err(|e| err(e.to_string()))?;
        let (rows, cols) = self.images.first().map(|i| (i.height, i.width)).unwrap_or((118, 116));
        let pixels = stacked(&self.images, rows, cols).ok_or_else(|| err("images of different sizes".into()))?;
        if self.looks.iter().any(|d| d.len() != self.images.len()) {
            return Err(err("a further look does not hold one image per mechanism".into()));
        }
        let looks = stacked(&self.looks.concat(), rows, cols).ok_or_else(|| err("further looks of another size".into()))?;
        let n = self.samples.len();
        let mech: Vec<i64> = self.samples.iter().map(|s| s.mechanism as i64).collect();
        let policy: Vec<u8> = self.samples.iter().map(|s| s.policy.index() as u8).collect();
        let mut params = vec![0f32; n * 3];
        for (i, s) in self.samples.iter().enumerate() {
            for (j, v) in s.params.iter().enumerate().take(3) {
                params[i * 3 + j] = *v as f32;
            }
        }
        let motion: Vec<f32> = self.samples.iter().map(|s| s.net_motion as f32).collect();
        let steps: Vec<i64> = self.samples.iter().map(|s| s.steps as i64).collect();
        let l = self.images.len();
        let recorded = self.samples.iter().filter(|s| s.displacement.is_some()).count();
        if recorded != 0 && recorded != n {
            return Err(err(format!("{recorded} of {n} interactions carry a displacement: all or none must")));
        }
        let displacement: Vec<f32> = self.samples.iter().flat_map(|s| s.displacement.unwrap_or_default()).map(|v| v as f32).collect();
        let mut arrays = vec![
            ("images".into(), Array::U8(&pixels, vec![l, rows as usize, cols as usize, 3])),
            ("mechanism".into(), Array::I64(&mech, vec![n])),
            ("policy".into(), Array::U8(&policy, vec![n])),
            ("params".into(), Array::F32(&params, vec![n, 3])),
            ("net_motion".into(), Array::F32(&motion, vec![n])),
            ("steps".into(), Array::I64(&steps, vec![n])),
        ];
        if recorded == n && n > 0 {
            arrays.push(("displacement".into(), Array::F32(&displacement, vec![n, 3])));
        }
        if !self.looks.is_empty() {
            arrays.push(("looks".into(), Array::U8(&looks, vec![self.looks.len(), l, rows as usize, cols as usize, 3])));
        }
        store::write(
            &dir.join("arrays.safetensors"),
            arrays,
            HashMap::from([("dataset_version".to_string(), DATASET_VERSION.to_string())]),
        )?;
        let header = Header {
            version: DATASET_VERSION,
            domain: self.domain,
            image_rows: rows,
            image_cols: cols,
            mechanisms: self.mechanisms.clone(),
            info: self.info.clone(),
        };
        let text = serde_json::to_string_pretty(&header).map_err(|e| err(e.to_string()))?;
        crate::fsutil::write_atomic(&dir.join("dataset.json"), &text).map_err(|e| err(e.to_string()))?;
        Ok(())
    }

    pub fn load(dir: &Path) -> Result<Dataset, PriorError> {
        let path = dir.display().to_string();
        let err = |detail: String| PriorError::Dataset { path: path.clone(), detail };
        let text = std::fs::read_to_string(dir.join("dataset.json")).map_err(|e| err(format!("cannot read dataset.json: {e}")))?;
        let header: Header = serde_json::from_str(&text).map_err(|e| err(format!("dataset.json is not valid: {e}")))?;
        if header.version != DATASET_VERSION {
            return Err(err(format!("format version {}, this build reads {DATASET_VERSION}", header.version)));
        }
        let file = Loaded::open(&dir.join("arrays.safetensors"))?;
        let (pixels, ishape) = file.u8("images")?;
        let l = header.mechanisms.len();
        let (rows, cols) = (header.image_rows as usize, header.image_cols as usize);
        file.expect_shape("images", &[l, rows, cols, 3], &ishape, "u8")?;
        let unstack = |pixels: &[u8]| -> Vec<RgbImage> {
            pixels.chunks_exact(rows * cols * 3).map(|c| RgbImage { width: cols as u32, height: rows as u32, data: c.to_vec() }).collect()
        };
        let images = unstack(&pixels);
        let looks = match file.has("looks")? {
            true => {
                let (p, shape) = file.u8("looks")?;
                let k = shape.first().copied().unwrap_or(0);
                file.expect_shape("looks", &[k, l, rows, cols, 3], &shape, "u8")?;
                unstack(&p).chunks(l.max(1)).map(|c| c.to_vec()).collect()
            }
            false => vec![],
        };
        let (mech, _) = file.i64("mechanism")?;
        let n = mech.len();
        let (policy, pshape) = file.u8("policy")?;
        file.expect_shape("policy", &[n], &pshape, "u8")?;
        let (params, ps) = file.f32("params")?;
        file.expect_shape("params", &[n, 3], &ps, "f32")?;
        let (motion, ms) = file.f32("net_motion")?;
        file.expect_shape("net_motion", &[n], &ms, "f32")?;
        let (steps, ss) = file.i64("steps")?;
        file.expect_shape("steps", &[n], &ss, "i64")?;
        let displacement = match file.has("displacement")? {
            true => {
                let (d, ds) = file.f32("displacement")?;
                file.expect_shape("displacement", &[n, 3], &ds, "f32")?;
                Some(d)
            }
            false => None,
        };
        let mut samples = Vec::with_capacity(n);
        for i in 0..n {
            let policy = match policy[i] {
                0 => PolicyType::Prismatic,
                1 => PolicyType::Revolute,
                p => return Err(err(format!("interaction {i} has unknown policy type {p}"))),
            };
            let m = mech[i];
            if m < 0 || m as usize >= l {
                return Err(err(format!("interaction {i} refers to mechanism {m} of {l}")));
            }
            samples.push(Sample {
                mechanism: m as usize,
                policy,
                params: params[i * 3..i * 3 + policy.dim()].iter().map(|&v| v as f64).collect(),
                net_motion: motion[i] as f64,
                steps: steps[i].max(0) as usize,
                displacement: displacement.as_ref().map(|d| [0, 1, 2].map(|j| d[i * 3 + j] as f64)),
            });
        }
        Ok(Dataset { domain: header.domain, mechanisms: header.mechanisms, images, looks, samples, info: header.info })
    }
}

/// The images' pixels one after the other; none when one is not `rows` × `cols`.
fn stacked(images: &[RgbImage], rows: u32, cols: u32) -> Option<Vec<u8>> {
    let mut pixels = Vec::with_capacity(images.len() * (rows * cols * 3) as usize);
    for img in images {
        if (img.height, img.width) != (rows, cols) {
            return None;
        }
        pixels.extend_from_slice(&img.data);
    }
    Some(pixels)
}
