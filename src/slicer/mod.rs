//! slicer (stage not built yet).
