//! The vision code of Brady & Wang, on plain image buffers: no simulator, GPU or window. Usable on
//! a user's own images (`agv corners`, `agv stereo`).
//!
//! So far: the image core (`image`), corners by Harris, Wang–Brady and SUSAN behind one interface
//! (`corners`), sparse stereo with DGL verification (`stereo`), Canny edges linked into contours
//! broken at junctions (`edges`), and the edge-based optic flow (`flow`: corner flow by
//! Lucas–Kanade, normal flow along the contours, and its propagation by Hildreth's, Gong–Brady's
//! or the wave–diffusion scheme; `agv flow`), and the first part of DROID (`droid`: the
//! per-point Kalman filter in anchored inverse depth). The rest of DROID and time to contact
//! follow (see the open issues).

pub mod corners;
pub mod droid;
pub mod edges;
pub mod flow;
pub mod image;
pub mod stereo;
