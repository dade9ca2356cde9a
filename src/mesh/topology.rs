//! Edge-based connectivity of a triangle mesh, from `shrink-morph-geometry` (shared with the
//! stripes plugin): see [`Topology`].

pub use shrink_morph_geometry::topology::{Topology, TopologyError};
