//! The vision code of Brady & Wang, on plain image buffers: no simulator, GPU or window. Usable on
//! a user's own images (`agv corners`).
//!
//! So far: the image core (`image`), Harris corners (`corners::harris`) and sparse stereo with
//! DGL verification (`stereo`). DROID, optic flow and time to contact follow (see the open issues).

pub mod corners;
pub mod image;
pub mod stereo;
