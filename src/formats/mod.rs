//! formats (stage not built yet).
