//! The golf study, on top of the generic runtime (`sim-runtime`): everything
//! about swinging a club is here, as data read from a scenario file and as
//! the experiments of the thesis.
//!
//! - [`scenario`]: a swing scenario (golfers and clubs as parameter sets,
//!   impact, release rules, metric outputs, controls, penalties);
//! - [`study`]: a scenario opened with its models; one golfer with one club
//!   simulated, scored and measured — the entry point;
//! - [`objective`]: clubhead speed minus the scenario's penalties;
//! - [`metrics`]: the rows of Table 3.1.2.1 and the other chapter-3 quantities;
//! - [`search`], [`calibrate`]: the optimisation of the controls and the
//!   calibration of the golfers;
//! - [`replay`]: the club alone driven by a swing's grip loads (§2.3.3);
//! - [`reproduce`]: the thesis's chapter-3 experiments as a report;
//! - [`report`]: plots.

pub mod calibrate;
pub mod locate;
pub mod metrics;
pub mod objective;
pub mod replay;
pub mod report;
pub mod reproduce;
pub mod scenario;
pub mod search;
pub mod study;

pub use study::{Setup, Simulated, Study, StudyError};
