//! toolpaths (stage not built yet).
