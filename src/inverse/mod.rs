//! inverse (stage not built yet).
