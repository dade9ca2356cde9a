//! profiles (stage not built yet).
