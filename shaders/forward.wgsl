// The forward pass: multitextured Phong lighting with three shading methods,
// one per def: PHONG_SHADING (per fragment), GOURAUD_SHADING (light-only sums
// D and S per vertex, interpolated) and FLAT_SHADING (one value per triangle
// at its provoking vertex, which WebGPU defines as the FIRST vertex, with the
// face normal). Other permutations come from `#ifdef` defs set by the
// pipeline key (engine/src/shader.rs); the lighting itself is in phong.wgsl.
// The maps are sampled per fragment in every method.

// Rust: gpu::ViewUniform.
struct ViewUniform {
    clip_from_relative: mat4x4<f32>, // relative = world - camera position
    forward: vec3<f32>,              // unit camera forward (world axes)
    orthographic: u32,
    exposure: f32,
    tone_mapping: u32,
    viewport_origin: vec2<f32>,      // the view's top-left pixel in its target
    origin_to_camera: vec3<f32>,     // camera - origin (objects are origin-relative)
    _pad2: f32,
}

// Rust: gpu_data::ObjectTransform. One per object in the object buffer.
struct ObjectTransform {
    world_from_local: mat4x4<f32>,   // origin-relative world_from_local
    normal_from_local: mat3x3<f32>,
}

// Rust: gpu_data::MaterialUniform. One per distinct material in the
// material buffer. UV transforms are two rows of a 2x3 matrix; each row's w
// holds the UV set (0 or 1) of that map.
struct MaterialUniform {
    ambient: vec3<f32>,
    shininess: f32,
    diffuse: vec3<f32>,
    alpha: f32,
    specular: vec3<f32>,
    alpha_cutoff: f32,
    emission: vec3<f32>,
    _pad: f32,
    diffuse_uv_u: vec4<f32>,
    diffuse_uv_v: vec4<f32>,
    specular_uv_u: vec4<f32>,
    specular_uv_v: vec4<f32>,
    emission_uv_u: vec4<f32>,
    emission_uv_v: vec4<f32>,
    ambient_uv_u: vec4<f32>,
    ambient_uv_v: vec4<f32>,
}

@group(0) @binding(0) var<uniform> view: ViewUniform;
// The draw's material (every instance of a draw shares it): the material
// buffer at the material's dynamic offset.
@group(1) @binding(0) var<uniform> material: MaterialUniform;
// Every object's transform, by object slot (each instance's slot is a
// per-instance vertex attribute: the draw list's slot array).
@group(1) @binding(9) var<storage, read> transforms: array<ObjectTransform>;
// One sampler per map (bindings 1-3: its wrap modes and filters), then the
// maps (bindings 4-6).
#ifdef DIFFUSE_MAP
@group(1) @binding(1) var diffuse_sampler: sampler;
@group(1) @binding(4) var diffuse_map: texture_2d<f32>;
#endif
#ifdef SPECULAR_MAP
@group(1) @binding(2) var specular_sampler: sampler;
@group(1) @binding(5) var specular_map: texture_2d<f32>;
#endif
#ifdef EMISSION_MAP
@group(1) @binding(3) var emission_sampler: sampler;
@group(1) @binding(6) var emission_map: texture_2d<f32>;
#endif
// The ambient map (an extension: c_a from it instead of the diffuse map).
#ifdef AMBIENT_MAP
@group(1) @binding(7) var ambient_sampler: sampler;
@group(1) @binding(8) var ambient_map: texture_2d<f32>;
#endif

#ifdef LIGHTMAP
// The object's atlas: its composite (sum_g w_g E_g over the bake's layers,
// redrawn by composite.wgsl when a weight changes), the Mixed lights'
// shadow mask, a bilinear clamped sampler.
@group(2) @binding(0) var lightmap: texture_2d<f32>;
@group(2) @binding(1) var shadow_mask: texture_2d<f32>;
@group(2) @binding(2) var lightmap_sampler: sampler;

// sum_g w_g E_g at a lightmap UV: one sample whatever the number of layers.
fn lightmap_light(uv: vec2<f32>) -> vec3<f32> {
    return textureSampleLevel(lightmap, lightmap_sampler, uv, 0.0).rgb;
}

// Beside the mask: per texel, which Mixed light each channel holds (its
// index in the bake's Mixed list plus one, 0 = none), and each Mixed light's
// slot in this view's light block (group 0: views select lights apart) (Rust: lightmaps::MAX_MIXED_LIGHTS, NO_SLOT).
@group(2) @binding(3) var mask_lights: texture_2d<u32>;
struct MixedSlots {
    slots: array<vec4<u32>, MIXED_SLOT_ROWS>,
}
@group(0) @binding(3) var<uniform> mixed_slots: MixedSlots;

// The Mixed lights' visibility at a lightmap UV (nothing to sample when the
// block holds no Mixed light).
fn mask_at(uv: vec2<f32>) -> vec4<f32> {
#ifdef LIGHTS_MIXED
    return textureSampleLevel(shadow_mask, lightmap_sampler, uv, 0.0);
#else
    return vec4<f32>(0.0);
#endif
}

// The Mixed light of each mask channel at the texel under a lightmap UV
// (nearest: indices do not filter).
fn mask_lights_at(uv: vec2<f32>) -> vec4<u32> {
#ifdef LIGHTS_MIXED_BY_TEXEL
    let size = vec2<i32>(textureDimensions(mask_lights));
    let texel = clamp(vec2<i32>(floor(uv * vec2<f32>(size))), vec2<i32>(0), size - vec2<i32>(1));
    return textureLoad(mask_lights, texel, 0);
#else
    return vec4<u32>(0u);
#endif
}

// The Mixed lights' specular at a lightmapped point, under each one's mask
// channel. LIGHTS_MIXED_BY_TEXEL: the light each channel names at its texel
// (four at most, whatever the number of Mixed lights); otherwise a loop
// over the Mixed lights. Baked lights are in the lightmap and never reach
// here.
fn mixed_lights(p: vec3<f32>, n: vec3<f32>, v: vec3<f32>, shininess: f32, uv: vec2<f32>) -> LightTerms {
    var total = LightTerms(vec3<f32>(0.0), vec3<f32>(0.0));
#ifdef LIGHTS_MIXED
    let mask = mask_at(uv);
    // Most texels see no Mixed light: nothing more to fetch or evaluate.
    if all(mask == vec4<f32>(0.0)) {
        return total;
    }
#ifdef LIGHTS_MIXED_BY_TEXEL
    let ids = mask_lights_at(uv);
    for (var c = 0u; c < 4u; c = c + 1u) {
        let id = ids[c];
        let visible = mask[c];
        if id > 0u && id <= 4u * MIXED_SLOT_ROWS && visible > 0.0 {
            let j = id - 1u;
            let slot = mixed_slots.slots[j / 4u][j % 4u];
            if slot < lights.count {
                let t = light_terms_ranged(light_at(min(slot, MAX_LIGHTS - 1u)), p, n, v, shininess, false);
                total.specular = total.specular + visible * t.specular;
            }
        }
    }
#else
    // Every Mixed light in turn, skipped where its channel reads 0 (its
    // light loads are uniform; the per-texel ones gather).
    let mixed_end = loop_bound(lights.dynamic_count + lights.mixed_count);
    for (var i = lights.dynamic_count; i < mixed_end; i = i + 1u) {
        let channel = light_at(i).mask_channel;
        let visible = select(select(mask.x, mask.y, channel == 1u), select(mask.z, mask.w, channel == 3u), channel >= 2u);
        if visible > 0.0 {
            let t = light_terms(light_at(i), p, n, v, shininess);
            total.specular = total.specular + visible * t.specular;
        }
    }
#endif
#endif
    return total;
}

// A lightmapped surface: the live lights in full, then the Mixed lights'
// specular.
fn sum_lights_lightmapped(p: vec3<f32>, n: vec3<f32>, v: vec3<f32>, shininess: f32, uv: vec2<f32>) -> LightTerms {
    return add_terms(live_lights(p, n, v, shininess), mixed_lights(p, n, v, shininess, uv));
}
#endif

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv0: vec2<f32>,
    @location(3) uv1: vec2<f32>,
#ifdef VERTEX_COLORS
    @location(4) color: vec4<f32>,
#endif
#ifdef LIGHTMAP
    @location(5) lightmap_uv: vec2<f32>,
#endif
#ifdef UNIFORM_INLINING_GUARD
    @builtin(vertex_index) vertex_index: u32,
#endif
    @location(6) slot: u32,
}

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) relative: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv0: vec2<f32>,
    @location(3) uv1: vec2<f32>,
#ifdef VERTEX_COLORS
    @location(4) color: vec4<f32>,
#endif
#ifdef GOURAUD_SHADING
    // Light-only sums of the vertex, for its front side and (two-sided
    // materials) its back side.
    @location(5) d_front: vec3<f32>,
    @location(6) s_front: vec3<f32>,
#ifdef TWO_SIDED
    @location(7) d_back: vec3<f32>,
    @location(8) s_back: vec3<f32>,
#endif
#endif
#ifdef FLAT_SHADING
    // The provoking (first) vertex's camera-relative position.
    @location(9) @interpolate(flat, first) flat_position: vec3<f32>,
#endif
#ifdef LIGHTMAP
    @location(10) lightmap_uv: vec2<f32>,
#endif
}

// V at a camera-relative point: to the eye, or -forward (orthographic, or
// at the eye itself).
fn view_vector(p: vec3<f32>) -> vec3<f32> {
    let dist = length(p);
    if view.orthographic == 0u && dist > 0.0 {
        return -p / dist;
    }
    return -view.forward;
}

@vertex
fn vs_main(in: VertexIn) -> VertexOut {
    var out: VertexOut;
#ifdef UNIFORM_INLINING_GUARD
    // Zero (no draw reaches vertex index 2^32 - 1), unknown to the compiler.
    inlining_guard = u32(in.vertex_index == 0xffffffffu);
#endif
    let instance = transforms[in.slot];
    let relative = instance.world_from_local * vec4<f32>(in.position, 1.0)
        - vec4<f32>(view.origin_to_camera, 0.0);
    out.clip = view.clip_from_relative * relative;
    out.relative = relative.xyz;
    // Normals leave the vertex stage unit length (then are interpolated and
    // renormalised per fragment); a zero normal stays zero so the fragment
    // stage falls back to the face normal.
    let n = instance.normal_from_local * in.normal;
    let n2 = dot(n, n);
    out.normal = select(vec3<f32>(0.0), n * inverseSqrt(n2), n2 > 0.0);
#ifdef GOURAUD_SHADING
    let v = view_vector(out.relative);
    // A zero vertex normal has no face to fall back on here: use V.
    let nv = select(v, out.normal, n2 > 0.0);
#ifdef LIGHTMAP
    // Per vertex, like the rest of Gouraud: the mask at the vertex.
    let front = sum_lights_lightmapped(out.relative, nv, v, material.shininess, in.lightmap_uv);
#else
    let front = sum_lights(out.relative, nv, v, material.shininess);
#endif
    out.d_front = front.diffuse;
    out.s_front = front.specular;
#ifdef TWO_SIDED
#ifdef LIGHTMAP
    let back = sum_lights_lightmapped(out.relative, -nv, v, material.shininess, in.lightmap_uv);
#else
    let back = sum_lights(out.relative, -nv, v, material.shininess);
#endif
    out.d_back = back.diffuse;
    out.s_back = back.specular;
#endif
#endif
#ifdef FLAT_SHADING
    out.flat_position = out.relative;
#endif
    out.uv0 = in.uv0;
    out.uv1 = in.uv1;
#ifdef LIGHTMAP
    out.lightmap_uv = in.lightmap_uv;
#endif
#ifdef VERTEX_COLORS
    out.color = in.color;
#endif
    return out;
}

// The UV a map reads: its set, then its transform.
fn map_uv(row_u: vec4<f32>, row_v: vec4<f32>, uv0: vec2<f32>, uv1: vec2<f32>) -> vec2<f32> {
    let uv = vec3<f32>(select(uv0, uv1, row_u.w > 0.5), 1.0);
    return vec2<f32>(dot(row_u.xyz, uv), dot(row_v.xyz, uv));
}

#ifdef DEBUG_VIEW
// A debug view's colour (Rust: shader::DebugView), written instead of the
// lit colour.
fn debug_color(in: VertexOut, p: vec3<f32>, n_face: vec3<f32>, terms: LightTerms) -> vec3<f32> {
#ifdef DEBUG_LIGHTMAP
#ifdef LIGHTMAP
    var baked = lightmap_light(in.lightmap_uv);
#ifdef PHONG_SHADING
    baked = baked + mixed_lights(p, normalize(select(n_face, in.normal, length(in.normal) > 1e-12)), view_vector(p), material.shininess, in.lightmap_uv).specular;
#endif
    return finish_color(baked, view.exposure, view.tone_mapping);
#else
    return vec3<f32>(0.03);
#endif
#endif
#ifdef DEBUG_NORMALS
    let n = select(n_face, normalize(in.normal), length(in.normal) > 1e-12);
    return 0.5 + 0.5 * n;
#endif
#ifdef DEBUG_UV_CHARTS
#ifdef LIGHTMAP
    let size = vec2<f32>(textureDimensions(lightmap));
    let block = floor(in.lightmap_uv * size / 4.0);
    let checker = f32((i32(block.x) + i32(block.y)) % 2 == 0);
    return mix(vec3<f32>(0.15), vec3<f32>(fract(in.lightmap_uv * 4.0), 0.6), 0.35 + 0.65 * checker);
#else
    let block = floor(in.uv0 * 8.0);
    let checker = f32((i32(block.x) + i32(block.y)) % 2 == 0);
    return vec3<f32>(0.25 + 0.25 * checker);
#endif
#endif
#ifdef DEBUG_LIGHT_RANGES
    var count = 0u;
    let live_end = loop_bound(lights.dynamic_count);
    for (var i = 0u; i < live_end; i = i + 1u) {
        let l = light_at(i);
        let d = length(l.position - p);
        let reaches = l.kind == LIGHT_DIRECTIONAL || l.range_mode == RANGE_NONE || d <= l.range;
        count = count + u32(reaches);
    }
    let ramp = array<vec3<f32>, 5>(
        vec3<f32>(0.05, 0.05, 0.3),
        vec3<f32>(0.1, 0.7, 0.1),
        vec3<f32>(0.85, 0.85, 0.1),
        vec3<f32>(0.95, 0.5, 0.05),
        vec3<f32>(0.9, 0.1, 0.1),
    );
    let shade = 0.4 + 0.6 * clamp(dot(n_face, normalize(-p)), 0.0, 1.0);
    return ramp[min(count, 4u)] * shade;
#endif
}
#endif

@fragment
fn fs_main(in: VertexOut, @builtin(front_facing) front_facing: bool) -> @location(0) vec4<f32> {
#ifdef UNIFORM_INLINING_GUARD
    // Zero (fragment x is never negative), unknown to the compiler.
    inlining_guard = u32(in.clip.x < 0.0);
#endif
    let p = in.relative;
    let v = view_vector(p);
    // Face normal from screen derivatives (computed in uniform control flow),
    // turned to face the viewer: the flat normal, and the fallback when the
    // interpolated normal vanishes.
    let face = cross(dpdx(p), dpdy(p));
    let face_len = length(face);
    var n_face = v;
    if face_len > 0.0 {
        n_face = face / face_len;
        n_face = select(-n_face, n_face, dot(n_face, v) >= 0.0);
    }

    var tex_d = vec4<f32>(1.0);
#ifdef DIFFUSE_MAP
    tex_d = textureSample(diffuse_map, diffuse_sampler, map_uv(material.diffuse_uv_u, material.diffuse_uv_v, in.uv0, in.uv1));
#endif
#ifdef VERTEX_COLORS
    tex_d = tex_d * in.color;
#endif
    var tex_s = vec4<f32>(1.0);
#ifdef SPECULAR_MAP
    tex_s = textureSample(specular_map, specular_sampler, map_uv(material.specular_uv_u, material.specular_uv_v, in.uv0, in.uv1));
#endif
    var tex_e = vec3<f32>(1.0);
#ifdef EMISSION_MAP
    tex_e = textureSample(emission_map, emission_sampler, map_uv(material.emission_uv_u, material.emission_uv_v, in.uv0, in.uv1)).rgb;
#endif
    // The ambient term's texture: the ambient map (times the vertex
    // colour) where there is one, else the diffuse map's.
    var tex_a = tex_d.rgb;
#ifdef AMBIENT_MAP
    tex_a = textureSample(ambient_map, ambient_sampler, map_uv(material.ambient_uv_u, material.ambient_uv_v, in.uv0, in.uv1)).rgb;
#ifdef VERTEX_COLORS
    tex_a = tex_a * in.color.rgb;
#endif
#endif

    let alpha = material.alpha * tex_d.a;
#ifdef ALPHA_MASK
    if alpha < material.alpha_cutoff {
        discard;
    }
#endif

#ifdef PHONG_SHADING
    var n = in.normal;
    let n_len = length(n);
    if n_len > 1e-12 {
        n = n / n_len;
    } else {
        n = n_face;
    }
#ifdef TWO_SIDED
    if !front_facing {
        n = -n;
    }
#endif
    var shininess = material.shininess;
#ifdef GLOSS_FROM_SPECULAR_ALPHA
    shininess = shininess * tex_s.a;
#endif
    // With LIGHTS_CLUSTERED the ranged live lights of this fragment's
    // cluster only; otherwise one loop over the block.
#ifdef LIGHTS_CLUSTERED
    let live = live_lights_clustered(p, n, v, shininess, in.clip.xy - view.viewport_origin, dot(p, view.forward));
#ifdef LIGHTMAP
    let mixed = mixed_lights(p, n, v, shininess, in.lightmap_uv);
    var terms = add_terms(live, mixed);
#else
    var terms = add_terms(live, static_lights(p, n, v, shininess));
#endif
#else
#ifdef LIGHTMAP
    var terms = sum_lights_lightmapped(p, n, v, shininess, in.lightmap_uv);
#else
    var terms = sum_lights(p, n, v, shininess);
#endif
#endif
#endif
#ifdef GOURAUD_SHADING
    var terms = LightTerms(in.d_front, in.s_front);
#ifdef TWO_SIDED
    if !front_facing {
        terms = LightTerms(in.d_back, in.s_back);
    }
#endif
#endif
#ifdef FLAT_SHADING
    // One value per triangle: at the provoking vertex, with the face normal
    // (already facing the viewer, so flipped on a two-sided back face).
#ifdef LIGHTMAP
    var terms = sum_lights_lightmapped(in.flat_position, n_face, view_vector(in.flat_position), material.shininess, in.lightmap_uv);
#else
    var terms = sum_lights(in.flat_position, n_face, view_vector(in.flat_position), material.shininess);
#endif
#endif
#ifdef LIGHTMAP
    // The baked static lights' diffuse light, per fragment in every method.
    terms.diffuse = terms.diffuse + lightmap_light(in.lightmap_uv);
#endif

    let c_a = material.ambient * tex_a;
    let c_d = material.diffuse * tex_d.rgb;
    let c_s = material.specular * tex_s.rgb;
#ifdef DEBUG_VIEW
    return vec4<f32>(debug_color(in, p, n_face, terms), 1.0);
#endif
    let total = material.emission * tex_e + c_a * lights.ambient + c_d * terms.diffuse + c_s * terms.specular;
    let color = finish_color(total, view.exposure, view.tone_mapping);
#ifdef ALPHA_BLEND
    return vec4<f32>(color, alpha);
#else
    return vec4<f32>(color, 1.0);
#endif
}
