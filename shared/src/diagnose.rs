//! Model-vs-recording diagnosis: replay recordings through the vehicle model, locate where and
//! when it disagrees, name the missing physics from a library of candidate terms fitted on
//! calibration recordings and accepted only if they improve held-out recordings, and say so
//! honestly when nothing in the library explains the mismatch.

pub mod compare;
pub mod fit;
pub mod library;
pub mod model;
pub mod recording;
pub mod scenarios;
pub mod select;
