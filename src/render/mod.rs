//! The offscreen renderer: wgpu with no window, on a GPU where there is one and on Mesa's lavapipe
//! (Vulkan on the CPU) where there is not. Per camera and frame it renders an 8-bit gray image
//! (what perception gets), metric depth along the optical axis and an instance id per pixel; a
//! stereo pair is one submission. [`truth`] derives optic flow and the true image corners from
//! these; [`crate::sensors::camera`] adds noise, blur, vibration and calibration error after.

pub mod gpu;
pub mod materials;
pub mod mesh;
pub mod truth;

use nalgebra::Isometry3;

use crate::math::Pose2;
use crate::robot::Intrinsics;
use crate::world::{Solid, World};
use mesh::Mesh;

#[derive(Debug, thiserror::Error)]
/// Why the GPU renderer could not start or render.
pub enum RenderError {
    #[error(
        "no graphics adapter found ({0}). On a machine without a GPU install Mesa's lavapipe Vulkan driver: `apt-get install mesa-vulkan-drivers libvulkan1` (scripts/setup.sh does it), and set WGPU_BACKEND=vulkan"
    )]
    /// No wgpu adapter could be found; the message says how to install a software one.
    NoAdapter(String),
    #[error("graphics device: {0}")]
    /// The device could not be opened or failed while rendering.
    Device(String),
    #[error("built-in asset: {0}")]
    /// An embedded texture or shader could not be decoded.
    Asset(String),
}

/// One rendered camera image with its per-pixel truth. Row-major, `width` x `height`.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// The rendered gray levels, row-major.
    pub gray: Vec<u8>,
    /// Depth along the optical axis, metres; 0 where the pixel sees nothing. Empty when the
    /// render was asked for gray only.
    pub depth: Vec<f32>,
    /// Instance id ([`mesh::ID_NONE`], [`mesh::ID_FLOOR`], [`mesh::thing_id`], targets).
    pub ids: Vec<u32>,
}

impl View {
    /// Depth in whole millimetres, saturating at 65.535 m (0 = nothing): for 16-bit files.
    pub fn depth_mm(&self) -> Vec<u16> {
        self.depth_units(1000.0)
    }

    /// Depth in whole `1 / per_metre` m units, saturating at 65535 of them (0 = nothing).
    pub fn depth_units(&self, per_metre: f32) -> Vec<u16> {
        self.depth
            .iter()
            .map(|d| (d * per_metre).round().clamp(0.0, 65535.0) as u16)
            .collect()
    }

    /// Gray level, depth (metres) and instance id of pixel (u right, v down).
    pub fn at(&self, u: usize, v: usize) -> (u8, f32, u32) {
        let k = v * self.width as usize + u;
        (self.gray[k], self.depth[k], self.ids[k])
    }
}

/// Ceiling lamps over the floor: up to 8, on a grid at 6 m.
fn lamps_for(world: &World) -> [[f32; 4]; 8] {
    let f = &world.factory.floor;
    let (sx, sy) = (f.max[0] - f.min[0], f.max[1] - f.min[1]);
    let (nx, ny) = if sx >= sy { (4, 2) } else { (2, 4) };
    let mut lamps = [[0.0f32; 4]; 8];
    for j in 0..ny {
        for i in 0..nx {
            lamps[j * nx + i] = [
                (f.min[0] + sx * (i as f64 + 0.5) / nx as f64) as f32,
                (f.min[1] + sy * (j as f64 + 0.5) / ny as f64) as f32,
                6.0,
                9.0,
            ];
        }
    }
    lamps
}

/// A renderer for one world and one camera model, with `views` images per submission.
pub struct Renderer {
    gpu: gpu::Gpu,
    first_mover_id: usize,
    /// The intrinsics the images are rendered with.
    pub intrinsics: Intrinsics,
}

impl Renderer {
    /// A renderer for `world` with the given camera intrinsics.
    pub fn new(
        world: &World,
        intrinsics: &Intrinsics,
        views: usize,
    ) -> Result<Renderer, RenderError> {
        let scene = Mesh::static_scene(world);
        let gpu = gpu::Gpu::new(
            &scene,
            intrinsics,
            lamps_for(world),
            views,
            world.movers.len(),
        )?;
        Ok(Renderer {
            gpu,
            first_mover_id: world.factory.solids.len() + world.unexpected.len(),
            intrinsics: *intrinsics,
        })
    }

    /// A renderer with nothing in its scene: a render is a bare clear and readback of the same
    /// targets, the baseline the scene's cost is compared with.
    pub fn bare(intrinsics: &Intrinsics, views: usize) -> Result<Renderer, RenderError> {
        let gpu = gpu::Gpu::new(&Mesh::default(), intrinsics, [[0.0; 4]; 8], views, 0)?;
        Ok(Renderer {
            gpu,
            first_mover_id: 0,
            intrinsics: *intrinsics,
        })
    }

    /// The adapter in use, for reports.
    pub fn adapter(&self) -> &str {
        &self.gpu.adapter
    }

    /// Render from each `camera_from_world` pose with the movers at `movers` (their solids and
    /// poses, in world order).
    pub fn render(
        &mut self,
        cameras: &[Isometry3<f64>],
        movers: &[(Solid, Pose2)],
    ) -> Result<Vec<View>, RenderError> {
        self.render_with(cameras, movers, true)
    }

    /// As [`Renderer::render`]; with `truth` false the views carry gray images only.
    pub fn render_with(
        &mut self,
        cameras: &[Isometry3<f64>],
        movers: &[(Solid, Pose2)],
        truth: bool,
    ) -> Result<Vec<View>, RenderError> {
        self.begin(cameras, movers, truth)?;
        self.finish()
    }

    /// Submit the render of [`Renderer::render_with`] and return while the device draws it;
    /// [`Renderer::finish`] waits for it. One at a time.
    pub fn begin(
        &mut self,
        cameras: &[Isometry3<f64>],
        movers: &[(Solid, Pose2)],
        truth: bool,
    ) -> Result<(), RenderError> {
        let mut dynamic = Mesh::default();
        for (k, (s, p)) in movers.iter().enumerate() {
            let placed = Solid {
                center: [p.x, p.y, s.center[2]],
                yaw: p.yaw,
                ..s.clone()
            };
            let material = materials::Material::from_name(&s.material);
            let id = mesh::thing_id(self.first_mover_id + k);
            if s.kind == crate::world::SolidKind::Box(crate::world::BoxKind::Person) {
                dynamic.add_person(&placed, *p, material, id);
            } else {
                dynamic.add_solid(&placed, *p, material, id);
            }
        }
        self.gpu.begin(cameras, &dynamic, truth)
    }

    /// The views of the render begun last, waiting for it (none begun: no views).
    pub fn finish(&mut self) -> Result<Vec<View>, RenderError> {
        self.gpu.finish()
    }
}
