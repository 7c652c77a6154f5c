//! The representative week's files, built into the binary (`campaigns/week/`).

pub(super) const FILES: &[(&str, &str)] = &[];
