//! The corridor demo, a host of the Phong engine: first-person walking with
//! collision ([`walk`]), the demo's World, toggles and bake ([`demo`]), keys
//! and input scripts ([`controls`]), the
//! HUD ([`hud`]), the window ([`window`]) and the headless mode ([`headless`]). The `phong`
//! binary (`src/main.rs`) starts the window, or runs the command line's
//! subcommands.

pub mod controls;
pub mod demo;
pub mod headless;
pub mod hud;
pub mod upscale;
pub mod walk;
pub mod window;
