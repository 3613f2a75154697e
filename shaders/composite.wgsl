// Lightmap layer compositing: the weighted sum of an atlas's layers,
// sum_g w_g E_g, written into one RGBA16F texture the forward pass samples
// once per fragment whatever the number of layers (Quake's light styles).
// Drawn as one full-screen triangle per atlas, only when a layer weight or
// the bake changed (engine/render/src/lightmaps.rs).

// Rust: lightmaps::CompositeUniform.
struct Composite {
    // Weight of array slice s at [s / 4][s % 4] (the renderer maps each
    // slice to its layer's weight).
    weights: array<vec4<f32>, 8>,
    // Slices in the atlas's layer array.
    count: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var layers: texture_2d_array<f32>;
@group(0) @binding(1) var<uniform> composite: Composite;

@vertex
fn vs(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    // (-1,-1), (3,-1), (-1,3): covers the target.
    let x = f32(i32(i & 1u) * 4 - 1);
    let y = f32(i32(i >> 1u) * 4 - 1);
    return vec4<f32>(x, y, 0.0, 1.0);
}

@fragment
fn fs(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    let texel = vec2<i32>(pos.xy);
    // `u32(pos.x < 0.0)` is a zero the compiler cannot see: the loop bound
    // is not uniform-only, which old lavapipe releases would otherwise
    // recompile per draw (engine/render/src/driver.rs).
    let count = min(composite.count, 32u) + u32(pos.x < 0.0);
    var e = vec3<f32>(0.0);
    for (var s = 0u; s < count; s = s + 1u) {
        e = e + composite.weights[s / 4u][s % 4u] * textureLoad(layers, texel, i32(s), 0).rgb;
    }
    return vec4<f32>(e, 1.0);
}
