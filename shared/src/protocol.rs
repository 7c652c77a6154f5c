//! Every type that crosses a process boundary (files read or written, JSON printed for scripts):
//! the wire and file formats are visible here and nowhere else.

pub mod campaign;
pub mod grid_file;
pub mod queue;
pub mod route_file;
pub mod sim_summary;
pub mod study;
pub mod trajectory;
pub mod vehicle_file;
