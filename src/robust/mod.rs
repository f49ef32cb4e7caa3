//! Robust estimation: a generic RANSAC over an estimator trait, and its instances.

pub mod fundamental;
pub mod loss;
pub mod ransac;
