//! pnlk's experiments, above the registration core: the paper's evaluations ([`eval`]), the
//! [`demo`], the timings of `pnlk bench` ([`bench`]), and what they produce — summaries
//! ([`report`]), charts ([`plot`]) and pictures of a registration ([`render`]).
//!
//! A user who only registers depends on `pnlk` and gets none of this.

pub mod bench;
pub mod demo;
mod error;
pub mod eval;
pub mod plot;
pub mod render;
pub mod report;

pub use error::LabError;
