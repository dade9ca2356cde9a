//! Integration tests of the mesh stage (METHOD.md §1): reading, validation with precise
//! messages naming the file and the problem, and the shared test meshes.

use std::path::{Path, PathBuf};

use shrink_morph::mesh::obj::{read_obj, write_obj};
use shrink_morph::mesh::validate::load_target;

mod common;

/// A fresh directory under the system temp dir, unique to this test and process.
fn scratch_dir(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("shrink-morph-mesh-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Writes `text` as `name` in a scratch directory and returns its path.
fn obj_file(test: &str, name: &str, text: &str) -> PathBuf {
    let path = scratch_dir(test).join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// Loading `text` must fail with an input error (exit code 2) whose message names the file
/// and contains every one of `expected`.
fn assert_rejected(test: &str, text: &str, expected: &[&str]) {
    let path = obj_file(test, &format!("{test}.obj"), text);
    let err = load_target(&path).expect_err("mesh must be rejected");
    let message = err.to_string();
    assert_eq!(err.exit_code(), 2, "{message}");
    assert!(
        message.starts_with(&format!("{}: ", path.display())),
        "message does not name the file: {message}"
    );
    eprintln!("{message}");
    for part in expected {
        assert!(message.contains(part), "`{part}` missing from: {message}");
    }
    assert!(!message.contains('\n'), "multi-line message: {message}");
    std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
}

#[test]
fn all_shared_meshes_load_and_validate() {
    let Some(dir) = common::paper_meshes::paper_meshes_or_skip() else {
        return;
    };
    let shared = |name: &str| dir.join(name);
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".obj"))
        .collect();
    names.sort();
    assert!(names.len() >= 6, "{names:?}");
    for name in &names {
        let (mesh, topology, summary) = load_target(&shared(name))
            .unwrap_or_else(|e| panic!("{name} should be a valid target: {e}"));
        eprintln!(
            "{name}: {summary}, dropped {}",
            summary.unreferenced_vertices_dropped
        );
        assert_eq!(summary.faces, mesh.face_count());
        assert_eq!(summary.boundary_loops, topology.boundary_loops.len());
        assert!(summary.boundary_loops >= 1);
    }
    // Vertex numbering is the file's: face.obj starts with `f 1//1 509//509 2//2`.
    let (face, _, _) = load_target(&shared("face.obj")).unwrap();
    assert_eq!(face.faces[0], [0, 508, 1]);
    assert_eq!(face.vertex_count(), 529);
}

/// Two triangles forming the unit square, the smallest valid target.
const SQUARE: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n";

#[test]
fn the_smallest_square_is_valid() {
    let path = obj_file("square", "square.obj", SQUARE);
    let (_, _, summary) = load_target(&path).unwrap();
    assert_eq!((summary.vertices, summary.faces, summary.edges), (4, 2, 5));
    std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
}

#[test]
fn missing_file_is_named() {
    let dir = scratch_dir("missing");
    let path = dir.join("nothing-here.obj");
    let message = load_target(&path).unwrap_err().to_string();
    assert_eq!(
        message,
        format!("{}: no such file or directory", path.display())
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn empty_mesh_is_rejected() {
    assert_rejected("empty", "# nothing\n", &["empty", "0 vertices", "0 faces"]);
    assert_rejected(
        "no_faces",
        "v 0 0 0\nv 1 0 0\nv 0 1 0\n",
        &["empty", "3 vertices, 0 faces"],
    );
}

#[test]
fn nan_and_infinite_coordinates_name_the_vertex() {
    assert_rejected(
        "nan",
        "v 0 0 0\nv 1 0 0\nv 1 NaN 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n",
        &["vertex 3 has a non-finite coordinate", "NaN"],
    );
    assert_rejected(
        "inf",
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 -inf\nf 1 2 3\nf 1 3 4\n",
        &["vertex 4 has a non-finite coordinate", "-inf"],
    );
}

#[test]
fn out_of_range_face_index_names_the_line_and_vertex() {
    assert_rejected(
        "out_of_range",
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 9\n",
        &[
            "line 6",
            "face refers to vertex 9",
            "defines only 4 vertices",
        ],
    );
    assert_rejected(
        "negative_out_of_range",
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nf -1 -2 -4\n",
        &["line 4", "vertex -4", "only 3 vertices"],
    );
}

#[test]
fn zero_area_face_is_named() {
    // Face 2 has three collinear corners (vertex 5 lies on the segment 1–3).
    assert_rejected(
        "zero_area",
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 0.5 0\nf 1 2 3\nf 1 5 3\nf 1 3 4\n",
        &["face 2 has zero area", "collinear"],
    );
}

#[test]
fn repeated_vertex_in_a_face_is_named() {
    assert_rejected(
        "repeated_vertex",
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 3\nf 1 3 4\n",
        &["face 2 uses the same vertex twice"],
    );
}

#[test]
fn non_manifold_edge_is_named() {
    // Three triangles share the edge 1–2 (fins).
    assert_rejected(
        "non_manifold_edge",
        "v 0 0 0\nv 1 0 0\nv 0.5 1 0\nv 0.5 -1 0\nv 0.5 0 1\nf 1 2 3\nf 2 1 4\nf 1 2 5\n",
        &["non-manifold edge between vertices 1 and 2"],
    );
}

#[test]
fn inconsistent_winding_is_named() {
    assert_rejected(
        "winding",
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 4 3\n",
        &["inconsistent winding", "faces 1 and 2"],
    );
}

#[test]
fn non_manifold_vertex_is_named() {
    // Two triangles touching only at vertex 1 (a bow tie).
    assert_rejected(
        "bow_tie",
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv -1 0 0\nv -1 -1 0\nf 1 2 3\nf 1 4 5\n",
        &["non-manifold vertex 1"],
    );
}

#[test]
fn several_components_say_how_many() {
    let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 5 0 0\nv 6 0 0\nv 5 1 0\nv 9 0 0\nv 10 0 0\nv 9 1 0\n\
                f 1 2 3\nf 4 5 6\nf 7 8 9\n";
    assert_rejected("components", text, &["3 separate connected components"]);
}

#[test]
fn closed_surface_is_rejected() {
    let tetrahedron = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 3\n";
    assert_rejected("closed", tetrahedron, &["closed surface", "no boundary"]);
}

#[test]
fn unreferenced_vertices_are_dropped_and_counted() {
    let text = "v 7 7 7\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 8 8 8\nf 2 3 4\nf 2 4 5\n";
    let path = obj_file("unreferenced", "unreferenced.obj", text);
    let (mesh, _, summary) = load_target(&path).unwrap();
    assert_eq!(summary.unreferenced_vertices_dropped, 2);
    assert_eq!(mesh.vertex_count(), 4);
    assert_eq!(mesh.faces, vec![[0, 1, 2], [0, 2, 3]]);
    std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
}

#[test]
fn a_mesh_with_a_hole_is_accepted() {
    // A square frame: outer square 0..3, inner square 1..2, eight triangles between.
    let text = "v 0 0 0\nv 3 0 0\nv 3 3 0\nv 0 3 0\nv 1 1 0\nv 2 1 0\nv 2 2 0\nv 1 2 0\n\
                f 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n";
    let path = obj_file("hole", "frame.obj", text);
    let (_, topology, summary) = load_target(&path).unwrap();
    assert_eq!((summary.boundary_loops, summary.holes), (2, 1));
    assert!((summary.outline_perimeter_mm - 12.0).abs() < 1e-12);
    assert!((summary.total_area_mm2 - 8.0).abs() < 1e-12);
    // The outline (longest loop) comes first.
    let mut outline = topology.boundary_loops[0].clone();
    outline.sort_unstable();
    assert_eq!(outline, vec![0, 1, 2, 3]);
    std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
}

#[test]
fn obj_write_read_round_trip_is_exact() {
    // The bundled example target: a mesh file in the repository, not a generated one.
    let cap = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/meshes/cap.obj");
    let (mesh, _, _) = load_target(&cap).unwrap();
    let dir = scratch_dir("round_trip");
    let path = dir.join("cap-copy.obj");
    write_obj(&path, &mesh).unwrap();
    let back = read_obj(&path).unwrap();
    assert_eq!(back.faces, mesh.faces);
    assert_eq!(back.positions.len(), mesh.positions.len());
    for (a, b) in back.positions.iter().zip(&mesh.positions) {
        for k in 0..3 {
            assert_eq!(a[k].to_bits(), b[k].to_bits());
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
