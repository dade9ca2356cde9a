//! calibrate (stage not built yet).
