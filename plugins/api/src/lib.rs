//! C ABI of shrink-morph plugins.
