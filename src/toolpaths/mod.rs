//! Toolpaths (METHOD.md §6–7): per-layer direction fields on the plate, curves from the
//! trajectory plugin, order from the ordering plugin, and one SVG picture per layer.

pub mod field;
pub mod svg;
