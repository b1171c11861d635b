// bevy_egui 0.42's egui shader (MIT OR Apache-2.0, src/render/egui.wgsl) with its two sRGB
// conversions computed by polynomials instead of `pow`. On a software rasteriser (lavapipe)
// the six `pow`s per pixel were a large part of the explorer's frame. The fits (minimax-like,
// on the non-linear segments only) are exact to the 8-bit output: colour fills round-trip
// byte for byte, and a texel times a vertex colour differs by at most 1/255 from the `pow`
// version (scripts/egui_srgb_fit.py derives and checks the coefficients).
struct Transform {
    scale: vec2<f32>,
    translation: vec2<f32>,
}

struct VertexInput {
    @location(0) position: vec2<f32>,
    @location(1) uv: vec2<f32>,
    @location(2) color: vec4<f32>,
}

struct VertexOutput {
    @builtin(position) position: vec4<f32>,
    @location(0) color: vec4<f32>,
    @location(1) uv: vec2<f32>,
}

@group(0) @binding(0) var<uniform> transform: Transform;

#ifdef BINDLESS
@group(1) @binding(0) var image_texture: binding_array<texture_2d<f32>>;
@group(1) @binding(1) var image_sampler: binding_array<sampler>;

// Fix for DX12 backend in wgpu which appears to only support struct immediates
// wgpu::backend::wgpu_core: Shader translation error for stage ShaderStages(FRAGMENT): HLSL: Unimplemented("immediate 'offset' has non-struct type; tracked by: https://github.com/gfx-rs/wgpu/issues/5683")
struct BindlessOffset {
    offset: u32,
};
var<immediate> offset: BindlessOffset;

#else //BINDLESS
@group(1) @binding(0) var image_texture: texture_2d<f32>;
@group(1) @binding(1) var image_sampler: sampler;
#endif // BINDLESS

// 0-1 linear  from  0-1 sRGB gamma: degree-5 fit of ((s + 0.055) / 1.055)^2.4 on
// [0.04045, 1] (max error 2.1e-5, i.e. under 0.1 of an output step).
fn linear_from_gamma_rgb(srgb: vec3<f32>) -> vec3<f32> {
    let cutoff = srgb < vec3<f32>(0.04045);
    let lower = srgb / vec3<f32>(12.92);
    let s = srgb;
    let higher = 1.010397038e-03 + s * (3.015663279e-02 + s * (5.388468209e-01 + s * (6.114135820e-01
        + s * (-2.411936052e-01 + s * 5.978710552e-02))));
    return select(higher, lower, cutoff);
}

// 0-1 sRGB gamma  from  0-1 linear: degree-4 fit of 1.055 w^(10/3) - 0.055 in w = rgb^(1/8)
// (three square roots) on [0.0031308, 1] (max error 2.4e-6).
fn gamma_from_linear_rgb(rgb: vec3<f32>) -> vec3<f32> {
    let cutoff = rgb < vec3<f32>(0.0031308);
    let lower = rgb * vec3<f32>(12.92);
    let w = sqrt(sqrt(sqrt(max(rgb, vec3<f32>(0.0)))));
    let higher = -6.476845316e-02 + w * (7.997052362e-02 + w * (-2.958391019e-01 + w * (1.093960056e+00
        + w * 1.866793496e-01)));
    return select(higher, lower, cutoff);
}

// 0-1 sRGBA gamma  from  0-1 linear.
fn gamma_from_linear_rgba(linear_rgba: vec4<f32>) -> vec4<f32> {
    return vec4<f32>(gamma_from_linear_rgb(linear_rgba.rgb), linear_rgba.a);
}

@vertex
fn vs_main(in: VertexInput) -> VertexOutput {
    let position = in.position * transform.scale + transform.translation;
    // Not sure why Egui does vertex color interpolation in sRGB but here we do it the same way as well.
    return VertexOutput(vec4<f32>(position, 0.0, 1.0), in.color, in.uv);
}

@fragment
fn fs_main(in: VertexOutput) -> @location(0) vec4<f32> {
    #ifdef BINDLESS
    let image_texture = image_texture[offset.offset];
    let image_sampler = image_sampler[offset.offset];
    #endif

    // Quoting the Egui's glsl shader:
    // "We multiply the colors in gamma space, because that's the only way to get text to look right."
    let texture_color_linear = textureSample(image_texture, image_sampler, in.uv);
    let texture_color_gamma = gamma_from_linear_rgba(texture_color_linear);
    let color_gamma = texture_color_gamma * in.color;

    return vec4<f32>(linear_from_gamma_rgb(color_gamma.rgb), color_gamma.a);
}
