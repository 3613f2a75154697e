//! Hot reload and debug views, as a host uses them: `reload_shaders` with
//! edited WGSL changes the frame, a broken edit is refused with the
//! compiler's message and the last good pipelines keep rendering, the
//! built-in sources restore the frame exactly; every debug view renders
//! something distinct from the lit frame and off restores it.

use glam::DVec3;
use phong_engine::gpu::{DebugView, Renderer, ShaderSources};
use phong_tests::{Scene, build};

fn lit_scene() -> Scene {
    let mut s = Scene::new(96, 64);
    build::perspective(&mut s.world, DVec3::new(0.0, 2.0, 3.0), DVec3::ZERO, 50.0);
    build::plane(&mut s.world, 4.0, 8, build::material(0.8, 0.5, 32.0));
    build::sphere(
        &mut s.world,
        DVec3::new(0.0, 0.5, 0.0),
        0.5,
        build::material(0.6, 0.8, 64.0),
    );
    let mut l = phong_engine::components::Light::point();
    l.range = Some(phong_engine::components::LightRange {
        radius: 6.0,
        window: phong_engine::components::RangeWindow::Smooth,
    });
    build::point_light(&mut s.world, DVec3::new(1.0, 2.0, 1.0), l);
    s
}

fn differing(a: &[u8], b: &[u8]) -> usize {
    a.chunks_exact(4)
        .zip(b.chunks_exact(4))
        .filter(|(p, q)| p != q)
        .count()
}

#[test]
fn an_edited_shader_reloads_a_broken_one_is_refused_and_the_builtin_restores_the_frame() {
    let mut s = lit_scene();
    let lit = s.gpu_srgb8();
    let builtin = ShaderSources::builtin();
    // An edit: the output colour inverted.
    let marker = "    return vec4<f32>(color, 1.0);";
    assert!(
        builtin.forward.contains(marker),
        "the forward pass's opaque output line"
    );
    let inverted = ShaderSources {
        forward: builtin
            .forward
            .replace(marker, "    return vec4<f32>(1.0 - color, 1.0);")
            .into(),
        ..builtin.clone()
    };
    let rebuilt = s
        .world
        .resource_mut::<Renderer>()
        .reload_shaders(inverted)
        .unwrap();
    assert!(rebuilt >= 1, "the permutations in use are rebuilt");
    let edited = s.gpu_srgb8();
    let n = differing(&lit, &edited);
    assert!(n > lit.len() / 4 / 4, "the edit shows: {n} pixels differ");
    // A broken edit: refused, with the compiler's message; the frame keeps
    // the last good (edited) shaders.
    let broken = ShaderSources {
        forward: format!("{}\nfn broken( {{", builtin.forward).into(),
        ..builtin.clone()
    };
    let e = s
        .world
        .resource_mut::<Renderer>()
        .reload_shaders(broken)
        .unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("shader"), "{msg}");
    assert_eq!(
        s.gpu_srgb8(),
        edited,
        "the last good pipelines keep rendering"
    );
    // A source that parses but breaks the interface (no fragment entry).
    let no_entry = ShaderSources {
        forward: builtin
            .forward
            .replace("fn fs_main(", "fn fs_main_renamed(")
            .into(),
        ..builtin.clone()
    };
    assert!(
        s.world
            .resource_mut::<Renderer>()
            .reload_shaders(no_entry)
            .is_err()
    );
    assert_eq!(s.gpu_srgb8(), edited);
    // Back to the built-in sources: the first frame exactly.
    s.world
        .resource_mut::<Renderer>()
        .reload_shaders(builtin)
        .unwrap();
    assert_eq!(s.gpu_srgb8(), lit);
}

#[test]
fn shader_sources_from_a_folder_name_the_missing_file() {
    let dir = phong_tests::output_dir("shader_sources");
    let e = ShaderSources::from_dir(&dir).unwrap_err().to_string();
    assert!(e.contains("phong.wgsl"), "{e}");
    let shipped = ShaderSources::source_dir();
    assert_eq!(
        ShaderSources::from_dir(shipped).unwrap(),
        ShaderSources::builtin()
    );
}

#[test]
fn every_debug_view_renders_its_own_frame_and_off_restores_the_lit_one() {
    let mut s = lit_scene();
    let lit = s.gpu_srgb8();
    let mut frames = Vec::new();
    for view in DebugView::ALL.into_iter().skip(1) {
        s.world
            .resource_mut::<Renderer>()
            .update_settings(|s| s.debug_view = view);
        assert_eq!(s.world.resource::<Renderer>().settings().debug_view, view);
        let f = s.gpu_srgb8();
        phong_tests::save_png(
            &phong_tests::output_dir("debug_views").join(format!("{view:?}.png")),
            s.size,
            &f,
        );
        assert!(
            differing(&lit, &f) > 96 * 64 / 4,
            "{view:?} differs from the lit frame"
        );
        frames.push((view, f));
    }
    for i in 0..frames.len() {
        for j in i + 1..frames.len() {
            assert_ne!(
                frames[i].1, frames[j].1,
                "{:?} vs {:?}",
                frames[i].0, frames[j].0
            );
        }
    }
    // Normals: the plane faces +y, so its pixels read (0.5, 1, 0.5) in
    // linear, about (188, 255, 188) in sRGB; the bottom-centre pixel is on
    // the plane.
    let normals = &frames
        .iter()
        .find(|(v, _)| *v == DebugView::Normals)
        .unwrap()
        .1;
    let i = ((63 * 96 + 48) * 4) as usize;
    let px = &normals[i..i + 3];
    assert!(
        px[1] == 255 && px[0].abs_diff(188) <= 2 && px[2].abs_diff(188) <= 2,
        "{px:?}"
    );
    // Light ranges: the one light's 6 m range covers the view: one light
    // (green) wherever the plane is seen.
    let ranges = &frames
        .iter()
        .find(|(v, _)| *v == DebugView::LightRanges)
        .unwrap()
        .1;
    let px = &ranges[i..i + 3];
    assert!(
        px[1] > px[0] && px[1] > px[2],
        "one light in range reads green: {px:?}"
    );
    s.world
        .resource_mut::<Renderer>()
        .update_settings(|s| s.debug_view = DebugView::Off);
    assert_eq!(s.gpu_srgb8(), lit);
}
