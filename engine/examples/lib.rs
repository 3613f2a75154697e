//! Hosts of the Phong engine, as examples (`cargo run -p phong_examples
//! --example NAME`): each owns its device and loop and uses only the public
//! API of `phong_engine`.
//!
//! - `winit_host`: a window with a wgpu surface, resizing, minimising and
//!   closing; `SCENE` (default `assets/scenes/showcase.ron`).
//! - `headless_png`: its own device, no window; renders a scene file to a
//!   PNG.
//! - `hud_host`: the engine's pass and a pass of the host's own (a HUD bar)
//!   recorded into one command encoder and submitted once.
//! - `readme_embed`: the README's embedding snippet, compiled and run for
//!   three frames into a texture (a test keeps the README's text equal to
//!   it).
//!
//! This library is empty; the examples are the point.

#![deny(missing_docs)]
