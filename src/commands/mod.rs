//! commands (stage not built yet).
