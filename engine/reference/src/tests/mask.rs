//! The discontinuity mask: silhouettes and creases of a cube, and a colour
//! seam of duplicated vertices between triangles that share a vertex.

use super::*;
use crate::mask::distance_to_segment;

#[test]
fn mask_covers_cube_silhouette_and_creases_but_not_face_centres() {
    let mut w = world(settings(0.2));
    perspective_camera(&mut w, DVec3::new(3.0, 2.5, 4.0), DVec3::ZERO, DVec3::Y);
    w.spawn((Mesh::new(cube(1.0)), material(), Transform::default()));
    w.spawn((
        Light::directional(Vec3::new(-0.4, -1.0, -0.3)),
        Transform::default(),
    ));
    let (iw, ih) = (96u32, 96u32);
    let img = render(&mut w, iw, ih);
    let view = View::from_world(&mut w, iw, ih).unwrap();
    let (wi, hi) = (iw as i64, ih as i64);
    let mut silhouette = 0;
    for y in 0..hi {
        for x in 0..wi {
            let i = (y * wi + x) as usize;
            for (dx, dy) in [(1, 0), (0, 1), (1, 1), (-1, 1)] {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || nx >= wi || ny >= hi {
                    continue;
                }
                let j = (ny * wi + nx) as usize;
                if img.covered[i] != img.covered[j] {
                    assert!(img.mask[i] && img.mask[j], "silhouette at {x},{y}");
                    silhouette += 1;
                }
            }
        }
    }
    assert!(silhouette > 50);
    for centre in [DVec3::X * 0.5, DVec3::Y * 0.5, DVec3::Z * 0.5] {
        let (x, y) = pixel_of(&view, centre);
        let i = (y * iw + x) as usize;
        assert!(img.covered[i] && !img.mask[i], "face centre {centre:?}");
    }
    for crease in [DVec3::new(0.5, 0.0, 0.5), DVec3::new(0.0, 0.5, 0.5)] {
        let (x, y) = pixel_of(&view, crease);
        assert!(img.mask[(y * iw + x) as usize], "crease {crease:?}");
    }
    let f = img.masked_fraction();
    assert!(f > 0.01 && f < 0.2, "masked fraction {f}");
}

#[test]
fn a_seam_of_duplicated_vertices_is_masked_even_where_triangles_share_a_vertex() {
    let mut w = world(settings(1.0));
    ortho_camera(&mut w, DVec3::new(0.0, 10.0, 0.0), DVec3::NEG_Z, 4.0);
    let white = [1.0, 1.0, 1.0, 1.0];
    let mesh = MeshData {
        positions: vec![
            [-1.0, 0.0, -1.0],
            [1.0, 0.0, -1.0],
            [1.0, 0.0, 1.0],
            [1.0, 0.0, 1.0],
            [-1.0, 0.0, 1.0],
        ],
        normals: vec![[0.0, 1.0, 0.0]; 5],
        uv0: vec![[0.0, 0.0]; 5],
        colors: Some(vec![
            white,
            white,
            [1.0, 0.0, 0.0, 1.0],
            [0.0, 0.0, 1.0, 1.0],
            white,
        ]),
        // Two triangles sharing only vertex 0; the diagonal 0-2 is a
        // colour seam (vertices 2 and 3 coincide).
        indices: vec![0, 2, 1, 0, 4, 3],
        ..MeshData::default()
    };
    w.spawn((
        Mesh::new(mesh),
        PhongMaterial {
            two_sided: true,
            ..material()
        },
        Transform::default(),
    ));
    let img = render(&mut w, 32, 32);
    // World (x, z) -> pixel: px = 8 x + 16, py = 8 z + 16.
    let (a, b) = (DVec2::new(8.0, 8.0), DVec2::new(24.0, 24.0));
    let mut near = 0;
    for y in 0..32u32 {
        for x in 0..32u32 {
            let p = DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
            let i = (y * 32 + x) as usize;
            if distance_to_segment(p, a, b) <= 1.0 {
                assert!(img.mask[i], "seam pixel {x},{y} masked");
                near += 1;
            } else if distance_to_segment(p, a, b) > 2.0
                && img.covered[i]
                && p.x > 11.0
                && p.x < 21.0
                && p.y > 11.0
                && p.y < 21.0
            {
                assert!(!img.mask[i], "pixel {x},{y} away from the seam not masked");
            }
        }
    }
    assert!(near > 20);
}
