// The Phong terms of docs/lighting-model.md, written once and shared by every
// entry point. The constants used here (MAX_LIGHTS, LIGHT_*, RANGE_*, CONE_*)
// are generated from the Rust definitions and prepended by the composer
// (engine/src/shader.rs); nothing here repeats a Rust value by hand.

// One light (Rust: gather::GpuLight; checked against naga's reflection).
struct Light {
    position: vec3<f32>,     // camera-relative (point, spot)
    kind: u32,
    direction: vec3<f32>,    // unit travel direction (directional, spot)
    range: f32,
    diffuse: vec3<f32>,      // i_d
    range_mode: u32,
    specular: vec3<f32>,     // i_s
    cone_mode: u32,
    attenuation: vec3<f32>,  // kc, kl, kq
    spot_exponent: f32,
    cos_outer: f32,          // cos(cutoff) or cos(outer)
    cos_inner: f32,          // cos(inner)
    mask_channel: u32,       // shadow-mask channel (Mixed lights)
    switched_on: u32,        // 0: a disabled light sent flagged (LIGHTS_ACTIVE_FLAG)
}

// The light UBO (Rust: gather::LightHeader followed by `count` lights).
// LIGHTS_SOA: the same 96 bytes per light, transposed: each of a light's
// six 16-byte rows in an array of its own (Rust: lights::soa_bytes).
#ifdef LIGHTS_SOA
struct LightBlock {
    ambient: vec3<f32>,
    count: u32,
    dynamic_count: u32,
    static_count: u32,
    mixed_count: u32,
    unranged_count: u32,
    layer_weights: array<vec4<f32>, 8>,
    position_kind: array<vec4<f32>, MAX_LIGHTS>,
    direction_range: array<vec4<f32>, MAX_LIGHTS>,
    diffuse_range_mode: array<vec4<f32>, MAX_LIGHTS>,
    specular_cone_mode: array<vec4<f32>, MAX_LIGHTS>,
    attenuation_exponent: array<vec4<f32>, MAX_LIGHTS>,
    cone_mask_switch: array<vec4<f32>, MAX_LIGHTS>,
}
#else
struct LightBlock {
    ambient: vec3<f32>,      // A = scene ambient + sum of enabled i_a
    count: u32,
    dynamic_count: u32,      // live range [0, dynamic_count)
    static_count: u32,
    mixed_count: u32,        // static range starts with the masked Mixed lights
    unranged_count: u32,     // live range starts with the lights without a range
    // w_g at [g / 4][g % 4]: the renderer composites the layers with them
    // (composite.wgsl); the forward pass samples the composite.
    layer_weights: array<vec4<f32>, 8>,
    lights: array<Light, MAX_LIGHTS>,
}
#endif

// The light block is part of the shared lighting module: every entry point
// that lights reads it here.
@group(0) @binding(1) var<uniform> lights: LightBlock;

// Light i of the block, whichever its layout.
fn light_at(i: u32) -> Light {
#ifdef LIGHTS_SOA
    let a = lights.position_kind[i];
    let b = lights.direction_range[i];
    let c = lights.diffuse_range_mode[i];
    let d = lights.specular_cone_mode[i];
    let e = lights.attenuation_exponent[i];
    let f = lights.cone_mask_switch[i];
    return Light(
        a.xyz, bitcast<u32>(a.w),
        b.xyz, b.w,
        c.xyz, bitcast<u32>(c.w),
        d.xyz, bitcast<u32>(d.w),
        e.xyz, e.w,
        f.x, f.y, bitcast<u32>(f.z), bitcast<u32>(f.w),
    );
#else
    return lights.lights[i];
#endif
}

// Light-only sums D = sum D_m and S = sum S_m.
struct LightTerms {
    diffuse: vec3<f32>,
    specular: vec3<f32>,
}

// x^n with x >= 0 and x^0 := 1 for every x (so n = 0 is legal). Selects,
// not branches: the two conditions cost two compares, where branches split
// a software rasteriser's SIMD lanes.
fn pow0(x: f32, n: f32) -> f32 {
    return select(select(pow(x, n), 0.0, x <= 0.0), 1.0, n == 0.0);
}

// D_m and S_m of one light at camera-relative point p with unit normal n,
// unit view vector v and shininess `shininess`. The light loop carries the
// code of the kinds the frame's block holds only (the LIGHTS_* defs, from
// the renderer's LightFeatures): a block of unranged point lights reads no
// kind, range or cone field and takes no branch.
fn light_terms(light: Light, p: vec3<f32>, n: vec3<f32>, v: vec3<f32>, shininess: f32) -> LightTerms {
    return light_terms_ranged(light, p, n, v, shininess, true);
}

// light_terms with the range applied either by an early return
// (`early_out`: where the fragments of a region mostly agree, as in the
// light loops, whose light is the same for every fragment) or by selects
// (where the light differs from fragment to fragment and an early return
// only splits the SIMD lanes: the Mixed lights a texel names). Callers pass
// a constant, so each inlined copy keeps one of the two.
fn light_terms_ranged(light: Light, p: vec3<f32>, n: vec3<f32>, v: vec3<f32>, shininess: f32, early_out: bool) -> LightTerms {
#ifdef LIGHTS_ACTIVE_FLAG
    // The lecture's first way to switch lights: every light is sent, the
    // switched-off ones flagged, and the shader branches on the flag.
    if light.switched_on == 0u {
        return LightTerms(vec3<f32>(0.0), vec3<f32>(0.0));
    }
#endif
    var l = n;
    var att = 1.0;
#ifdef LIGHTS_DIRECTIONAL
    l = -light.direction;
#endif
#ifdef LIGHTS_POSITIONAL
#ifdef LIGHTS_DIRECTIONAL
    if light.kind != LIGHT_DIRECTIONAL {
#endif
        let to_light = light.position - p;
        let d = length(to_light);
#ifdef LIGHTS_RANGED
        // The lecture's "source too far -> skip": beyond a hard range, and
        // beyond a smooth one (where its window is exactly 0).
        let beyond_hard = light.range_mode == RANGE_HARD && d > light.range;
        let beyond_smooth = light.range_mode == RANGE_SMOOTH && d >= light.range;
        if early_out && (beyond_hard || beyond_smooth) {
            return LightTerms(vec3<f32>(0.0), vec3<f32>(0.0));
        }
#endif
        l = select(n, to_light / d, d > 0.0);
        let k = light.attenuation;
        att = 1.0 / max(k.x + k.y * d + k.z * d * d, 1e-4);
#ifdef LIGHTS_RANGED
        if early_out {
            if light.range_mode == RANGE_SMOOTH {
                let q = d / light.range;
                let w = clamp(1.0 - q * q * q * q, 0.0, 1.0);
                att = att * w * w;
            }
        } else {
            let q = d / light.range;
            let w = clamp(1.0 - q * q * q * q, 0.0, 1.0);
            att = att * select(select(1.0, 0.0, beyond_hard), w * w, light.range_mode == RANGE_SMOOTH);
        }
#endif
#ifdef LIGHTS_DIRECTIONAL
    }
#endif
#endif
#ifdef LIGHTS_SPOT
    if light.kind == LIGHT_SPOT {
        let s = min(dot(light.direction, -l), 1.0);
        if light.cone_mode == CONE_EXPONENT {
            att = att * select(0.0, pow0(max(s, 0.0), light.spot_exponent), s > light.cos_outer);
        } else if light.cone_mode == CONE_SMOOTH {
            att = att * smoothstep(light.cos_outer, light.cos_inner, s);
        }
    }
#endif
    let n_dot_l = dot(n, l);
    let r = 2.0 * n_dot_l * n - l;
    let spec = select(0.0, pow0(max(dot(r, v), 0.0), shininess), n_dot_l > 1e-4);
    return LightTerms(att * max(n_dot_l, 0.0) * light.diffuse, att * spec * light.specular);
}

// Lavapipe before Mesa 23.1 compiles a new copy of a shader at every draw
// when a loop or branch condition depends only on uniform-buffer values
// ("uniform inlining", engine/src/driver.rs) and never frees it. With
// UNIFORM_INLINING_GUARD (set only for such a driver) every light-loop bound
// gets `inlining_guard` added: a zero that the entry points compute from a
// builtin, so no loop bound is uniform-only and the driver stops inlining
// after its first try. Other drivers compile the plain bounds.
#ifdef UNIFORM_INLINING_GUARD
var<private> inlining_guard: u32 = 0u;
#endif

fn loop_bound(n: u32) -> u32 {
#ifdef UNIFORM_INLINING_GUARD
    return min(n, MAX_LIGHTS) + inlining_guard;
#else
    return min(n, MAX_LIGHTS);
#endif
}

fn add_terms(a: LightTerms, b: LightTerms) -> LightTerms {
    return LightTerms(a.diffuse + b.diffuse, a.specular + b.specular);
}

// D and S over the block's lights [start, end) (the loop runs to the count
// only).
fn sum_range(p: vec3<f32>, n: vec3<f32>, v: vec3<f32>, shininess: f32, start: u32, end: u32) -> LightTerms {
    var total = LightTerms(vec3<f32>(0.0), vec3<f32>(0.0));
    let stop = loop_bound(end);
    for (var i = start; i < stop; i = i + 1u) {
        let t = light_terms(light_at(i), p, n, v, shininess);
        total.diffuse = total.diffuse + t.diffuse;
        total.specular = total.specular + t.specular;
    }
    return total;
}

// The live range: dynamic lights, and static ones no applied bake holds.
fn live_lights(p: vec3<f32>, n: vec3<f32>, v: vec3<f32>, shininess: f32) -> LightTerms {
    return sum_range(p, n, v, shininess, 0u, lights.dynamic_count);
}

// The static range, for surfaces without a lightmap.
fn static_lights(p: vec3<f32>, n: vec3<f32>, v: vec3<f32>, shininess: f32) -> LightTerms {
    return sum_range(p, n, v, shininess, lights.dynamic_count, lights.count);
}

// Sums D and S over every uploaded light (one loop: live and static
// ranges are contiguous).
fn sum_lights(p: vec3<f32>, n: vec3<f32>, v: vec3<f32>, shininess: f32) -> LightTerms {
    return sum_range(p, n, v, shininess, 0u, lights.count);
}

#ifdef LIGHTS_CLUSTERED
// Rust: clusters::ClusterHeader.
struct ClusterHeader {
    grid: vec4<u32>,  // tiles across, tiles down, slices, tile size (px)
    depth: vec4<f32>, // near, slice scale, orthographic (1) or not, unused
}

// The light clusters (Rust: clusters::build): per cluster an offset into
// `data` and a count, then the lists of light indices.
struct Clusters {
    header: ClusterHeader,
    data: array<u32>,
}

@group(0) @binding(2) var<storage, read> clusters: Clusters;

// The cluster of a fragment (pixel: framebuffer position; depth: distance
// along the camera's forward axis): the index of its first cell word.
fn cluster_cell(pixel: vec2<f32>, depth: f32) -> u32 {
    let g = clusters.header.grid;
    let dp = clusters.header.depth;
    let tx = min(u32(pixel.x) / g.w, g.x - 1u);
    let ty = min(u32(pixel.y) / g.w, g.y - 1u);
    var s = (depth - dp.x) * dp.y;
    if dp.z < 0.5 {
        s = log(max(depth, dp.x) / dp.x) * dp.y;
    }
    let k = min(u32(max(s, 0.0)), g.z - 1u);
    return 2u * ((k * g.y + ty) * g.x + tx);
}

// The live lights at a fragment: the unranged ones in full, the ranged ones
// of its cluster only.
fn live_lights_clustered(p: vec3<f32>, n: vec3<f32>, v: vec3<f32>, shininess: f32, pixel: vec2<f32>, depth: f32) -> LightTerms {
    var total = sum_range(p, n, v, shininess, 0u, lights.unranged_count);
    let cell = cluster_cell(pixel, depth);
    let start = clusters.data[cell];
    let stop = start + loop_bound(clusters.data[cell + 1u]);
    for (var j = start; j < stop; j = j + 1u) {
        let t = light_terms(light_at(min(clusters.data[j], MAX_LIGHTS - 1u)), p, n, v, shininess);
        total.diffuse = total.diffuse + t.diffuse;
        total.specular = total.specular + t.specular;
    }
    return total;
}

#endif

// Exposure, optional tone mapping, clamp: the last step of every method.
fn finish_color(c: vec3<f32>, exposure: f32, tone_mapping: u32) -> vec3<f32> {
    var x = c * exposure;
    if tone_mapping == TONE_MAP_REINHARD {
        x = x / (vec3<f32>(1.0) + x);
    }
    return clamp(x, vec3<f32>(0.0), vec3<f32>(1.0));
}
