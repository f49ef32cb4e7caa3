//! Seeded synthetic scenes for tests and benchmarks: random generic cameras around a
//! person-sized point cloud, and the reference scene of issue #2.

pub mod scene;
