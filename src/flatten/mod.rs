//! flatten (stage not built yet).
