//! agv: a navigation stack for a simulated automated guided vehicle.
//!
//! Stages, one module each (see `docs/ARCHITECTURE.md`): [`world`] and [`robot`] load the inputs,
//! [`sim`] is the physics and holds the truth, [`sensors`] turn the simulation into measurements,
//! the [`stack`] ([`localise`] + [`nav`]) turns measurements into wheel commands, [`run`] closes
//! the loop and scores it, [`record`] writes rerun recordings.
//! The vision of Brady & Wang (`perception`: corners, stereo, edges and optic flow) depends on
//! nothing but plain image buffers; the stack runs it on the cameras' images.

pub mod error;
pub mod localise;
pub mod math;
pub mod nav;
pub mod observation;
pub mod perception;
pub mod record;
pub mod render;
pub mod robot;
pub mod run;
pub mod sensors;
pub mod sim;
pub mod stack;
pub mod sweep;
pub mod viewer;
pub mod world;

pub use error::FileError;
