//! The corridor demo, a host of the Phong engine: first-person walking with
//! collision ([`walk`]), the demo's World, toggles and bake ([`demo`]), the
//! window ([`window`]) and the headless mode ([`headless`]). The `phong`
//! binary (`src/main.rs`) starts the window, or runs the command line's
//! subcommands.

pub mod demo;
pub mod headless;
pub mod walk;
pub mod window;
