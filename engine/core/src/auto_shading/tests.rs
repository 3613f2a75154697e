//! Unit tests of the shapes and the prediction together (the system is
//! tested in `tests/tests/engine/auto_shading.rs`).

use glam::DVec3;

use super::*;
use crate::components::{Light, PhongMaterial};
use crate::mesh;

fn material(specular: f32, shininess: f32) -> PhongMaterial {
    PhongMaterial {
        diffuse: glam::Vec3::splat(0.7),
        specular: glam::Vec3::splat(specular),
        shininess,
        ..Default::default()
    }
}

fn at_distance(shape: MeshShape, d: f64) -> (MeshShape, Vec<(Light, DVec3)>) {
    let light = Light::point();
    (
        shape,
        vec![(light, shape.centre + DVec3::Y * (shape.radius + d))],
    )
}

#[test]
fn a_sphere_s_shape_is_its_tessellation() {
    let coarse = MeshShape::of(&mesh::uv_sphere(1.0, 8, 4));
    let fine = MeshShape::of(&mesh::uv_sphere(1.0, 64, 32));
    // 8 segments, 4 rings: 45 degrees between neighbouring normals
    // around and along, more across a quad's diagonal; 64 x 32: about
    // 5.6 degrees, 8 across the diagonal.
    assert!((0.78..1.1).contains(&coarse.normal_turn), "{coarse:?}");
    assert!(
        (0.09..0.16).contains(&fine.normal_turn) && fine.edge < 0.15,
        "{fine:?}"
    );
    assert!((coarse.radius - 1.0).abs() < 1e-6, "{coarse:?}");
    // A cube's faces are flat: no turn across an edge of one face.
    assert_eq!(MeshShape::of(&mesh::cube(1.0)).normal_turn, 0.0);
}

#[test]
fn the_error_falls_with_tessellation_and_distance_and_rises_with_gloss() {
    let err = |segments: u32, d: f64, spec: f32, n: f32| {
        let (s, l) = at_distance(
            MeshShape::of(&mesh::uv_sphere(0.5, segments, segments / 2)),
            d,
        );
        gouraud_error_codes(&s, &material(spec, n), &l, 0.0)
    };
    assert!(err(64, 2.0, 0.1, 8.0) < err(16, 2.0, 0.1, 8.0));
    assert!(err(64, 8.0, 0.1, 8.0) < err(64, 1.0, 0.1, 8.0));
    assert!(err(64, 2.0, 0.9, 128.0) > err(64, 2.0, 0.1, 8.0));
    // A dense matte sphere under a distant light in a lit room: within
    // 8 codes (on black its terminator is not); a coarse glossy one
    // under a near light: far outside.
    let lit_room = |segments: u32, d: f64| {
        let (s, l) = at_distance(
            MeshShape::of(&mesh::uv_sphere(0.5, segments, segments / 2)),
            d,
        );
        gouraud_error_codes(&s, &material(0.05, 8.0), &l, 0.1)
    };
    assert!(lit_room(128, 4.0) < 8.0, "{}", lit_room(128, 4.0));
    assert!(err(128, 4.0, 0.05, 8.0) > lit_room(128, 4.0));
    assert!(err(8, 0.5, 0.9, 64.0) > 40.0, "{}", err(8, 0.5, 0.9, 64.0));
}

#[test]
fn a_floor_under_a_lamp_has_no_terminator_and_a_sphere_has_one() {
    let floor = MeshShape::of(&mesh::plane(4.0, 8));
    assert_eq!(floor.normal_spread, 0.0);
    let above = vec![(Light::point(), DVec3::new(0.0, 2.0, 0.0))];
    let m = material(0.0, 8.0);
    let flat = gouraud_error_codes(&floor, &m, &above, 0.1);
    // Distance 2 m above the floor (not 0 from its bounding sphere):
    // the fall-off term alone, a code or two.
    assert!(flat < 3.0, "{flat}");
    let ball = MeshShape::of(&mesh::uv_sphere(2.0, 8, 4));
    assert!(ball.normal_spread > 3.0);
    assert!(gouraud_error_codes(&ball, &m, &above, 0.1) > flat);
}

#[test]
fn only_curved_edges_can_carry_a_terminator() {
    // A cube's faces are flat with their face normals: no edge along
    // which N.L can change sign.
    let cube = MeshShape::of(&mesh::cube(0.8));
    assert_eq!(
        (cube.kink_turn, cube.kink_tilt, cube.kink_edge),
        (0.0, 0.0, 0.0)
    );
    assert_eq!(MeshShape::of(&mesh::plane(12.0, 24)).kink_edge, 0.0);
    // A pillar: the side's edges (its quads' diagonal, 0.254 m), not
    // the caps' flat fans (0.35 m from rim to centre).
    let pillar = MeshShape::of(&mesh::cylinder(0.35, 4.0, 48, 16));
    let side =
        (0.25f64.powi(2) + (2.0 * 0.35 * (std::f64::consts::PI / 48.0).sin()).powi(2)).sqrt();
    assert!((pillar.edge - 0.35).abs() < 1e-6, "{pillar:?}");
    assert!((pillar.kink_edge - side).abs() < 1e-6, "{pillar:?}");
    assert!((pillar.kink_turn - std::f64::consts::TAU / 48.0).abs() < 1e-6);
    // On a circle of radius R an edge of length e leaves its normals'
    // plane by e sin(turn / 2): the around edge, 0.046 m x 0.065.
    let around = 2.0 * 0.35 * (std::f64::consts::PI / 48.0).sin();
    let tilt = around * (std::f64::consts::PI / 48.0).sin();
    assert!((pillar.kink_tilt - tilt).abs() < 1e-6, "{pillar:?} {tilt}");
}

#[test]
fn a_light_counts_only_the_triangles_that_can_face_it() {
    // A pillar 4 m tall: its top cap (+Y, the 0.35 m fan edges) cannot
    // face a lamp beside it below the top, nor the bottom cap (-Y); the
    // side's groups (+-X, +-Z) can, with their 0.254 m edges.
    let pillar = MeshShape::of(&mesh::cylinder(0.35, 4.0, 48, 16));
    let at = DVec3::new(1.5, 0.6, 0.0);
    let beside = Some(at);
    let [px, nx, py, ny, pz, nz, zero] = pillar.facing;
    assert!(!zero.used);
    assert!((py.edge - 0.35).abs() < 1e-6 && py.spread < 1e-6, "{py:?}");
    assert!(!py.can_face(beside, DVec3::ZERO) && !ny.can_face(beside, DVec3::ZERO));
    assert!(py.can_face(Some(DVec3::new(0.0, 3.0, 0.0)), DVec3::ZERO));
    for side in [px, nx, pz, nz] {
        assert!(
            side.edge < 0.26 && side.can_face(beside, DVec3::ZERO),
            "{side:?}"
        );
    }
    // The prediction with the lamp beside uses the side's edges; a
    // two-sided material lights the caps' back faces, so their longer
    // edges count and the error is larger.
    let m = material(0.1, 12.0);
    let lamp = vec![(Light::point(), at)];
    let one_sided = gouraud_error_codes(&pillar, &m, &lamp, 0.05);
    let two_sided = PhongMaterial {
        two_sided: true,
        ..m.clone()
    };
    let both = gouraud_error_codes(&pillar, &two_sided, &lamp, 0.05);
    assert!(both > one_sided, "{both} vs {one_sided}");
    // A directional light from below faces only the bottom cap and
    // the sides.
    assert!(ny.can_face(None, DVec3::NEG_Y) && !py.can_face(None, DVec3::NEG_Y));
}

#[test]
fn a_flat_box_has_no_terminator_term_and_a_hard_range_has_a_cut() {
    // One lamp beside a crate: its faces face both ways, but flat
    // faces carry no kink, so the error is the fall-off's alone.
    let crate_ = MeshShape::of(&mesh::cube(0.8));
    let m = material(0.0, 8.0);
    let lamp = |range: Option<(f32, crate::components::RangeWindow)>| {
        let mut l = Light::point();
        l.range = range.map(|(radius, window)| crate::components::LightRange { radius, window });
        vec![(l, DVec3::new(2.0, 0.0, 0.0))]
    };
    let plain = gouraud_error_codes(&crate_, &m, &lamp(None), 0.1);
    let mut sphere_like = crate_;
    sphere_like.kink_turn = 0.3;
    sphere_like.kink_edge = crate_.edge;
    assert!(
        gouraud_error_codes(&sphere_like, &m, &lamp(None), 0.1) > plain,
        "the kink counts only with curved edges"
    );
    // A hard range through the box (1.6 to 2.4 m away): the cut, far
    // over the fall-off's error; wholly inside (r = 10): no cut; a
    // smooth window ending there bends the light as steeply as a cut
    // across these 1.1 m faces (its error, on top of the ambient term,
    // is no smaller: the floor test in tests/ has a window many edges
    // wide).
    use crate::components::RangeWindow::{Hard, Smooth};
    let cut = gouraud_error_codes(&crate_, &m, &lamp(Some((2.0, Hard))), 0.1);
    assert!(cut > plain + 10.0, "{cut} vs {plain}");
    let inside = gouraud_error_codes(&crate_, &m, &lamp(Some((10.0, Hard))), 0.1);
    assert!((inside - plain).abs() < 1e-9, "{inside} vs {plain}");
    let smooth = gouraud_error_codes(&crate_, &m, &lamp(Some((2.0, Smooth))), 0.1);
    assert!(smooth > plain + 10.0, "{plain} {smooth} {cut}");
}

#[test]
fn lights_out_of_range_or_disabled_add_nothing() {
    let shape = MeshShape::of(&mesh::uv_sphere(0.5, 8, 4));
    let mut far = Light::point();
    far.range = Some(crate::components::LightRange {
        radius: 1.0,
        window: crate::components::RangeWindow::Hard,
    });
    let mut off = Light::point();
    off.enabled = false;
    let m = material(0.9, 64.0);
    let lights = vec![
        (far, DVec3::new(0.0, 5.0, 0.0)),
        (off, DVec3::new(0.0, 1.0, 0.0)),
    ];
    assert_eq!(gouraud_error_codes(&shape, &m, &lights, 0.02), 0.0);
}
