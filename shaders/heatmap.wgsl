// Polar heatmap of one action-space slice (explorer). The data texture holds the raw grid
// (x: angle parameter, y: radial parameter); this shader does the polar mapping and the
// colour map, so a refresh only uploads 40 × 20 floats.
#import bevy_pbr::forward_io::VertexOutput

@group(#{MATERIAL_BIND_GROUP}) @binding(0) var data: texture_2d<f32>;
// x: value at the bottom of the colour scale, y: at the top, z: mapping (0 slider, 1 door),
// w: colour map (0 viridis, 1 magma-like).
@group(#{MATERIAL_BIND_GROUP}) @binding(1) var<uniform> params: vec4<f32>;

const PI: f32 = 3.14159265358979;

// Polynomial fit of matplotlib's viridis (Matt Zucker, CC0).
fn viridis(t: f32) -> vec3<f32> {
    let c0 = vec3<f32>(0.2777273272234177, 0.005407344544966578, 0.3340998053353061);
    let c1 = vec3<f32>(0.1050930431085774, 1.404613529898575, 1.384590162594685);
    let c2 = vec3<f32>(-0.3308618287255563, 0.214847559468213, 0.09509516302823659);
    let c3 = vec3<f32>(-4.634230498983486, -5.799100973351585, -19.33244095627987);
    let c4 = vec3<f32>(6.228269936347081, 14.17993336680509, 56.69055260068105);
    let c5 = vec3<f32>(4.776384997670288, -13.74514537774601, -65.35303263337234);
    let c6 = vec3<f32>(-5.435455855934631, 4.645852612178535, 26.3124352495832);
    return c0 + t * (c1 + t * (c2 + t * (c3 + t * (c4 + t * (c5 + t * c6)))));
}

fn magma(t: f32) -> vec3<f32> {
    let c0 = vec3<f32>(-0.002136485053939582, -0.000749655052795221, -0.005386127855323933);
    let c1 = vec3<f32>(0.2516605407371642, 0.6775232436837668, 2.494026599312351);
    let c2 = vec3<f32>(8.353717279216625, -3.577719514958484, 0.3144679030132573);
    let c3 = vec3<f32>(-27.66873308576866, 14.26473078096533, -13.64921318813922);
    let c4 = vec3<f32>(52.17613981234068, -27.94360607168351, 12.94416944238394);
    let c5 = vec3<f32>(-50.76852536473588, 29.04658282127291, 4.23415299384598);
    let c6 = vec3<f32>(18.65570506591883, -11.48977351997711, -5.601961508734096);
    return c0 + t * (c1 + t * (c2 + t * (c3 + t * (c4 + t * (c5 + t * c6)))));
}

@fragment
fn fragment(in: VertexOutput) -> @location(0) vec4<f32> {
    let p = vec2<f32>(in.uv.x - 0.5, 0.5 - in.uv.y) * 2.0;
    let r = length(p);
    if r > 1.0 {
        return vec4<f32>(0.012, 0.012, 0.016, 1.0);
    }
    var theta = atan2(p.y, p.x);
    if theta < 0.0 {
        theta = theta + 2.0 * PI;
    }
    let size = vec2<f32>(textureDimensions(data));
    var col: f32;
    var row: f32;
    var wrap = false;
    if params.z < 0.5 {
        // Sliders: θ is the motion direction on screen (both cameras look along −y, world +x
        // on screen-left): θ = pitch + π for q > 0, pitch + 2π for q < 0; radius = |q|.
        var pitch_frac: f32;
        var q_frac: f32;
        if theta < PI {
            pitch_frac = theta / PI;
            q_frac = 0.5 + 0.5 * r;
        } else {
            pitch_frac = (theta - PI) / PI;
            q_frac = 0.5 - 0.5 * r;
        }
        col = pitch_frac * (size.x - 1.0);
        row = q_frac * (size.y - 1.0);
    } else {
        // Doors: θ = hinge pitch over [0, 2π) (the direction from the handle to the hinge on
        // screen; columns do not repeat the seam), radius = the chosen parameter's range.
        col = theta / (2.0 * PI) * size.x;
        row = r * (size.y - 1.0);
        wrap = true;
    }
    let v = bilinear(col, row, size, wrap);
    if v < -5e29 {
        // The acquisition where the agent passes over redundant tries (heatmap.rs PASSED_OVER).
        return vec4<f32>(srgb_to_linear(vec3<f32>(0.32, 0.32, 0.34)), 1.0);
    }
    let t = clamp((v - params.x) / max(params.y - params.x, 1e-12), 0.0, 1.0);
    var rgb: vec3<f32>;
    if params.w < 0.5 {
        rgb = viridis(t);
    } else {
        rgb = magma(t);
    }
    // The colour maps are sRGB; the view target expects linear values.
    return vec4<f32>(srgb_to_linear(clamp(rgb, vec3<f32>(0.0), vec3<f32>(1.0))), 1.0);
}

fn srgb_to_linear(c: vec3<f32>) -> vec3<f32> {
    let lo = c / 12.92;
    let hi = pow((c + 0.055) / 1.055, vec3<f32>(2.4));
    return select(hi, lo, c <= vec3<f32>(0.04045));
}

// Bilinear interpolation between the four nearest grid values (columns wrap for doors).
fn bilinear(col: f32, row: f32, size: vec2<f32>, wrap: bool) -> f32 {
    let c = clamp(col, 0.0, size.x - 1.0 + select(0.0, 1.0, wrap));
    let rr = clamp(row, 0.0, size.y - 1.0);
    let c0 = floor(c);
    let r0 = floor(rr);
    let fc = c - c0;
    let fr = rr - r0;
    let n = i32(size.x);
    var i0 = i32(c0);
    var i1 = i0 + 1;
    if wrap {
        i0 = i0 % n;
        i1 = i1 % n;
    } else {
        i0 = min(i0, n - 1);
        i1 = min(i1, n - 1);
    }
    let j0 = i32(r0);
    let j1 = min(j0 + 1, i32(size.y) - 1);
    let a = mix(textureLoad(data, vec2<i32>(i0, j0), 0).r, textureLoad(data, vec2<i32>(i1, j0), 0).r, fc);
    let b = mix(textureLoad(data, vec2<i32>(i0, j1), 0).r, textureLoad(data, vec2<i32>(i1, j1), 0).r, fc);
    return mix(a, b, fr);
}
