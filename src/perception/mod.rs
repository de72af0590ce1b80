//! The vision code of Brady & Wang, on plain image buffers: no simulator, GPU or window. Usable on
//! a user's own images (`agv corners`, `agv stereo`).
//!
//! So far: the image core (`image`), corners by Harris, Wang–Brady and SUSAN behind one interface
//! (`corners`), sparse stereo with DGL verification (`stereo`), and Canny edges linked into
//! contours broken at junctions (`edges`), and the normal flow along them (`flow`): the first
//! steps of the seed's edge-based optic flow. Corner flow, its propagation, DROID and time to
//! contact follow (see the open issues).

pub mod corners;
pub mod edges;
pub mod flow;
pub mod image;
pub mod stereo;
