//! Triangle-mesh geometry shared by the shrink-morph host and its plugins, so that both read
//! the same connectivity and compute the same measures and line fields:
//!
//! - [`topology`]: unique edges, face neighbours and boundary loops ([`Topology`], with
//!   manifold checks) or the bare edge table ([`EdgeTable`]);
//! - [`operators`]: face areas, corner cotangents and lumped vertex masses;
//! - [`field`]: line-field wrapping, doubled-angle averaging from faces to vertices and the
//!   per-layer field θ1 + t_k·θ2.
//!
//! This crate depends on neither the host nor any plugin.

pub mod field;
pub mod operators;
pub mod topology;

pub use field::{
    interpolate_line_angle, layer_angle, layer_field, layer_fraction, line_angle_difference,
    vertex_angles_from_faces, wrap_line_angle,
};
pub use operators::{
    face_areas, face_cotangents, lumped_mass, lumped_mass_from_areas, plate_corner_cotangents,
    plate_face_areas, triangle_area,
};
pub use topology::{EdgeTable, Topology, TopologyError};
