//! simulate (stage not built yet).
