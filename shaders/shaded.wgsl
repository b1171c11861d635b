// Cheap Lambert shading for the explorer's 3D view: one directional key light, a fill from
// the camera side and ambient. PBR costs several times more per pixel on a software
// rasteriser (lavapipe), and the scene is a few flat-coloured boxes and cylinders.
#import bevy_pbr::forward_io::VertexOutput

@group(#{MATERIAL_BIND_GROUP}) @binding(0) var<uniform> color: vec4<f32>;

@fragment
fn fragment(in: VertexOutput) -> @location(0) vec4<f32> {
    let n = normalize(in.world_normal);
    let key = normalize(vec3<f32>(0.45, 0.75, 0.85));
    let fill = normalize(vec3<f32>(-0.6, 0.5, 0.3));
    let light = 0.30 + 0.62 * max(dot(n, key), 0.0) + 0.18 * max(dot(n, fill), 0.0);
    return vec4<f32>(color.rgb * light, color.a);
}
