//! Procedural textures for the realistic style, generated on the CPU from a seed (no downloaded
//! assets): value noise on a hashed lattice, shaped into paint, wood grain, brushed metal or
//! plastic. Pure functions of (finish, colour, seed, size): the same seed gives the same bytes.

use super::look::{Finish, Surface};

/// An `n × n` RGBA8 (sRGB) texture of `surface`, row-major from v = 0.
pub fn texture_rgba(surface: &Surface, n: u32) -> Vec<u8> {
    let mut out = Vec::with_capacity((n * n * 4) as usize);
    let seed = surface.texture_seed;
    for row in 0..n {
        for col in 0..n {
            let (u, v) = ((col as f64 + 0.5) / n as f64, (row as f64 + 0.5) / n as f64);
            let shade = shade(surface.finish, seed, u, v);
            for c in surface.colour {
                out.push(((c * shade).clamp(0.0, 1.0) * 255.0).round() as u8);
            }
            out.push(255);
        }
    }
    out
}

/// Brightness factor of a finish at (u, v) in [0, 1]².
fn shade(finish: Finish, seed: u64, u: f64, v: f64) -> f64 {
    match finish {
        Finish::Paint => 1.0 + 0.08 * (fbm(seed, u * 6.0, v * 6.0) - 0.5),
        Finish::Wood => {
            // Growth rings across v, warped by low-frequency noise; fibres along u.
            let warp = 1.6 * fbm(seed, u * 1.5, v * 3.0);
            let rings = 0.5 + 0.5 * (std::f64::consts::TAU * (v * 7.0 + warp)).sin();
            let fibre = noise(seed ^ 0x9e37, u * 2.0, v * 90.0);
            0.72 + 0.22 * rings.powf(1.5) + 0.1 * (fibre - 0.5)
        }
        Finish::Metal => 0.88 + 0.2 * (noise(seed, u * 3.0, v * 120.0) - 0.5) + 0.06 * (fbm(seed ^ 1, u * 4.0, v * 4.0) - 0.5),
        Finish::Plastic => 1.0 + 0.05 * (hash01(seed, (u * 4096.0) as i64, (v * 4096.0) as i64) - 0.5),
    }
}

/// Three octaves of value noise, in [0, 1].
fn fbm(seed: u64, x: f64, y: f64) -> f64 {
    let (mut sum, mut amp, mut freq, mut norm) = (0.0, 1.0, 1.0, 0.0);
    for octave in 0..3u64 {
        sum += amp * noise(seed.wrapping_add(octave.wrapping_mul(0x51_7cc1_b727_220a)), x * freq, y * freq);
        norm += amp;
        amp *= 0.5;
        freq *= 2.0;
    }
    sum / norm
}

/// Smoothly interpolated lattice noise in [0, 1].
fn noise(seed: u64, x: f64, y: f64) -> f64 {
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (sx, sy) = (fx * fx * (3.0 - 2.0 * fx), fy * fy * (3.0 - 2.0 * fy));
    let (i, j) = (x0 as i64, y0 as i64);
    let lerp = |a: f64, b: f64, t: f64| a + (b - a) * t;
    let top = lerp(hash01(seed, i, j), hash01(seed, i + 1, j), sx);
    let bottom = lerp(hash01(seed, i, j + 1), hash01(seed, i + 1, j + 1), sx);
    lerp(top, bottom, sy)
}

/// A lattice point's value in [0, 1) (splitmix64 of the seed and coordinates).
fn hash01(seed: u64, i: i64, j: i64) -> f64 {
    let mut z = seed ^ (i as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ (j as u64).wrapping_mul(0xc2b2_ae3d_27d4_eb4f);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn textures_are_seeded_and_keep_their_base_colour() {
        let s = |finish, seed| Surface { colour: [0.6, 0.4, 0.2], finish, texture_seed: seed };
        for finish in [Finish::Paint, Finish::Wood, Finish::Metal, Finish::Plastic] {
            let a = texture_rgba(&s(finish, 3), 32);
            assert_eq!(a.len(), 32 * 32 * 4);
            assert_eq!(a, texture_rgba(&s(finish, 3), 32), "{finish:?}: same seed, same bytes");
            assert_ne!(a, texture_rgba(&s(finish, 4), 32), "{finish:?}: another seed, another texture");
            // The mean stays near the base colour (within the finish's shading range) and the
            // texture is not flat.
            let red: Vec<f64> = a.chunks_exact(4).map(|p| p[0] as f64 / 255.0).collect();
            let mean = red.iter().sum::<f64>() / red.len() as f64;
            let spread = red.iter().cloned().fold(0.0, f64::max) - red.iter().cloned().fold(1.0, f64::min);
            assert!((mean / 0.6 - 0.9).abs() < 0.15, "{finish:?}: mean red {mean}");
            assert!(spread > 0.01, "{finish:?}: a flat texture");
        }
    }
}
