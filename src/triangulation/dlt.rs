//! TODO: filled in by the work on issue 2.
