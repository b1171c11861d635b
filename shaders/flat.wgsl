// Flat colour for the context images (spec §3.1: no lighting, pixel = 0.6 · 255 · material RGB).
// Cheaper per pixel than bevy's unlit StandardMaterial on a software rasteriser.
#import bevy_pbr::forward_io::VertexOutput

@group(#{MATERIAL_BIND_GROUP}) @binding(0) var<uniform> color: vec4<f32>;

@fragment
fn fragment(in: VertexOutput) -> @location(0) vec4<f32> {
    return color;
}
