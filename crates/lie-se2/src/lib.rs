//! The planar special Euclidean group SE(2), its Lie algebra se(2) and dual se(2)*: poses, twists and wrenches for planar robots.
//!
//! (Under construction.)
#![deny(missing_docs)]
