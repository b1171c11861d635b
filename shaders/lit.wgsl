// The explorer's realistic 3D view: a look's surface lit cheaply. The surface's procedural
// texture, the look's key light (bevy's directional light 0, one cascade, with its shadow map)
// and ambient fill; Lambert diffuse and a normalised Blinn-Phong highlight whose sharpness
// follows the finish's roughness, metals tinting it. llvmpipe runs every branch of a shader
// under lane masks, so a fragment pays for all the code a shader holds: bevy's StandardMaterial
// (and its shadow lookup, which selects and blends cascades and filters with up to 18 samples)
// cost this view 300 ms a frame on lavapipe (docs/results/studies/render-cost.md). The context
// images keep the StandardMaterial.
#import bevy_pbr::forward_io::VertexOutput
#import bevy_pbr::mesh_view_bindings::{view, lights, directional_shadow_textures, directional_shadow_textures_comparison_sampler}

// x: perceptual roughness, y: metallic.
@group(#{MATERIAL_BIND_GROUP}) @binding(0) var<uniform> finish: vec4<f32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(1) var base_texture: texture_2d<f32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(2) var base_sampler: sampler;

const PI: f32 = 3.141592653589793;

// The key light's shadow in its one cascade: bevy's biases, one comparison sample with the
// hardware's 2 x 2 filter; unshadowed outside the cascade.
fn key_shadow(position: vec3<f32>, n: vec3<f32>, view_z: f32) -> f32 {
    let light = &lights.directional_lights[0];
    let cascade = &(*light).cascades[0];
    let offset = position + (*light).shadow_normal_bias * (*cascade).texel_size * n
        + (*light).shadow_depth_bias * (*light).direction_to_light;
    let clip = (*cascade).clip_from_world * vec4<f32>(offset, 1.0);
    let ndc = clip.xyz / clip.w;
    let uv = ndc.xy * vec2<f32>(0.5, -0.5) + vec2<f32>(0.5);
#ifdef NO_ARRAY_TEXTURES_SUPPORT
    let lit = textureSampleCompare(directional_shadow_textures, directional_shadow_textures_comparison_sampler, uv, ndc.z);
#else
    let layer = i32((*light).depth_texture_base_index);
    let lit = textureSampleCompareLevel(directional_shadow_textures, directional_shadow_textures_comparison_sampler, uv, layer, ndc.z);
#endif
    let inside = all(abs(ndc.xy) <= vec2<f32>(1.0)) && ndc.z >= 0.0 && ndc.z <= 1.0 && -view_z <= (*cascade).far_bound;
    return select(1.0, lit, inside);
}

@fragment
fn fragment(in: VertexOutput) -> @location(0) vec4<f32> {
    let base = textureSample(base_texture, base_sampler, in.uv).rgb;
    let metallic = finish.y;
    let roughness = clamp(finish.x, 0.089, 1.0);
    let a = roughness * roughness;
    let n = normalize(in.world_normal);
    let v = normalize(view.world_position - in.world_position.xyz);
    let f0 = mix(vec3<f32>(0.04), base, metallic);
    let diffuse_colour = base * (1.0 - metallic);
    var colour = (diffuse_colour + f0) * lights.ambient_color.rgb;
    if lights.n_directional_lights > 0u {
        let light = &lights.directional_lights[0];
        let l = (*light).direction_to_light;
        let ndl = max(dot(n, l), 0.0);
        let view_z = dot(vec4<f32>(view.view_from_world[0].z, view.view_from_world[1].z,
            view.view_from_world[2].z, view.view_from_world[3].z), in.world_position);
        var shadow = 1.0;
        if (*light).num_cascades > 0u {
            shadow = key_shadow(in.world_position.xyz, n, view_z);
        }
        let shininess = 2.0 / (a * a) - 2.0;
        let h = normalize(l + v);
        let highlight = (shininess + 8.0) / (8.0 * PI) * pow(max(dot(n, h), 0.0), shininess);
        colour += (diffuse_colour / PI + f0 * highlight) * (*light).color.rgb * ndl * shadow;
    }
    return vec4<f32>(view.exposure * colour, 1.0);
}
