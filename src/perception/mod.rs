//! The vision code of Brady & Wang, on plain image buffers: no simulator, GPU or window. Usable on
//! a user's own images (`agv corners`).
//!
//! So far: the image core (`image`) and Harris corners (`corners::harris`). Stereo, DROID, optic
//! flow and time to contact follow (see the open issues).

pub mod corners;
pub mod image;
