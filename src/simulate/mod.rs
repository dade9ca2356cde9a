//! Forward simulation (METHOD.md §3).

pub mod dual;
pub mod element;
