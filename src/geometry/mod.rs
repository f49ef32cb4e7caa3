//! Multi-view geometry: two-view (fundamental, essential), three-view (trifocal) and
//! four-view (quadrifocal) relations, and the estimators built on them.

pub mod eight_point;
pub mod essential;
pub mod focal;
pub mod fundamental;
pub mod normalize;
pub mod quadrifocal;
pub mod seven_point;
pub mod trifocal;
