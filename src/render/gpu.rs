//! The wgpu side: device, pipeline, textures, per-view targets, one submission per stereo pair,
//! readback with row padding stripped.

use nalgebra::{Isometry3, Matrix4};
use wgpu::util::DeviceExt;

use super::materials::{ALL, TEXTURE_SIZE};
use super::mesh::{Mesh, Vertex};
use super::{RenderError, View};
use crate::robot::Intrinsics;

/// Room per mover in the dynamic buffers: a box of up to 4 x 4 x 4 m in 1 m cells.
const MOVER_VERTICES: usize = 5 * 25;
const MOVER_INDICES: usize = 5 * 16 * 6;

/// Near and far clip planes, metres.
pub const NEAR: f64 = 0.05;
/// Far clip plane, metres.
pub const FAR: f64 = 200.0;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Uniforms {
    clip_from_world: [[f32; 4]; 4],
    camera_from_world: [[f32; 4]; 4],
    lamps: [[f32; 4]; 8],
    key: [f32; 4],
    ambient: [f32; 4],
}

/// Column-major f32 copy of a matrix, as WGSL expects.
fn to_cols(m: &Matrix4<f64>) -> [[f32; 4]; 4] {
    let mut out = [[0.0f32; 4]; 4];
    for (c, col) in out.iter_mut().enumerate() {
        for (r, v) in col.iter_mut().enumerate() {
            *v = m[(r, c)] as f32;
        }
    }
    out
}

/// Clip space (wgpu: x right, y up, depth 0..1) from the OpenCV camera frame, for pinhole
/// intrinsics with pixel centres at integer coordinates (pixel (0, 0) covers [-0.5, 0.5)).
pub fn clip_from_camera(k: &Intrinsics) -> Matrix4<f64> {
    let (w, h) = (k.width as f64, k.height as f64);
    let a = FAR / (FAR - NEAR);
    Matrix4::new(
        2.0 * k.fx / w,
        0.0,
        (2.0 * k.cx + 1.0) / w - 1.0,
        0.0,
        0.0,
        -2.0 * k.fy / h,
        1.0 - (2.0 * k.cy + 1.0) / h,
        0.0,
        0.0,
        0.0,
        a,
        -a * NEAR,
        0.0,
        0.0,
        1.0,
        0.0,
    )
}

/// How one readback buffer's mapping ended.
type MapResult = Result<(), wgpu::BufferAsyncError>;

/// A render submitted and not yet read back.
struct InFlight {
    idx: wgpu::SubmissionIndex,
    /// Views drawn.
    views: usize,
    /// Whether depth and ids were drawn too.
    truth: bool,
    /// The readback buffers' mappings, one report each.
    mapped: std::sync::mpsc::Receiver<MapResult>,
}

struct Targets {
    gray: wgpu::Texture,
    depth: wgpu::Texture,
    ids: wgpu::Texture,
    zbuf: wgpu::Texture,
    uniforms: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    readback: [wgpu::Buffer; 3],
}

/// The wgpu device, its pipeline and the static scene's buffers, rendering `views` camera images
/// per submission with gray, depth and instance-id targets read back to the CPU.
pub struct Gpu {
    device: wgpu::Device,
    queue: wgpu::Queue,
    /// Gray, depth and id targets.
    pipeline: wgpu::RenderPipeline,
    /// The gray target alone.
    gray_pipeline: wgpu::RenderPipeline,
    static_vertices: wgpu::Buffer,
    static_indices: wgpu::Buffer,
    static_count: u32,
    dynamic_vertices: wgpu::Buffer,
    dynamic_indices: wgpu::Buffer,
    dynamic_capacity: usize,
    views: Vec<Targets>,
    intrinsics: Intrinsics,
    lamps: [[f32; 4]; 8],
    /// The render begun and not yet finished.
    in_flight: Option<InFlight>,
    /// Name of the graphics adapter in use.
    pub adapter: String,
}

fn padded_row(width: u32, bytes_per_pixel: u32) -> u32 {
    (width * bytes_per_pixel).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
        * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT
}

impl Gpu {
    /// Upload `scene` and set up the pipeline for the intrinsics, lamps, `views` images per
    /// submission and room for `dynamic_capacity` mover instances.
    pub fn new(
        scene: &Mesh,
        intrinsics: &Intrinsics,
        lamps: [[f32; 4]; 8],
        views: usize,
        dynamic_capacity: usize,
    ) -> Result<Gpu, RenderError> {
        let (device, queue, adapter_name) = open_device(intrinsics)?;
        let (albedo_view, sampler) = material_textures(&device, &queue)?;
        let bgl = scene_bind_group_layout(&device);
        let pipeline = scene_pipeline(&device, &bgl, true);
        let gray_pipeline = scene_pipeline(&device, &bgl, false);
        let (static_vertices, static_indices) = static_buffers(&device, scene);
        let dynamic_capacity = dynamic_capacity.max(1);
        let (dynamic_vertices, dynamic_indices) = dynamic_buffers(&device, dynamic_capacity);
        let (w, h) = (intrinsics.width, intrinsics.height);
        let views = (0..views)
            .map(|_| view_targets(&device, &bgl, &albedo_view, &sampler, w, h))
            .collect();
        Ok(Gpu {
            device,
            queue,
            pipeline,
            gray_pipeline,
            static_vertices,
            static_indices,
            static_count: scene.indices.len() as u32,
            dynamic_vertices,
            dynamic_indices,
            dynamic_capacity,
            views,
            intrinsics: *intrinsics,
            lamps,
            in_flight: None,
            adapter: adapter_name,
        })
    }

    /// Submit the render of one image per pose (`camera_from_world`, at most the number of
    /// views made), with the given moving boxes, in one submission, and return at once: the
    /// device draws it (on lavapipe's threads) while the caller goes on; [`Gpu::finish`] waits
    /// for it and reads it back. With `truth` false only the gray images will be read back
    /// (depth and ids stay on the device, and come back empty): the closed loop needs no more
    /// unless it records or evaluates. One render at a time: a second `begin` before its
    /// `finish` is refused.
    pub fn begin(
        &mut self,
        poses: &[Isometry3<f64>],
        dynamic: &Mesh,
        truth: bool,
    ) -> Result<(), RenderError> {
        if self.in_flight.is_some() {
            return Err(RenderError::Device(
                "a render was begun while the last one was not finished".into(),
            ));
        }
        self.check_room(poses.len(), dynamic)?;
        self.upload_dynamic(dynamic);
        let proj = clip_from_camera(&self.intrinsics);
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("frame"),
            });
        for (view, pose) in self.views.iter().zip(poses) {
            self.write_uniforms(view, &proj, pose);
            self.encode_pass(&mut encoder, view, dynamic, truth);
            self.encode_copies(&mut encoder, view, truth);
        }
        let idx = self.queue.submit([encoder.finish()]);
        let n = poses.len();
        let mapped = self.map_readbacks(n, targets(truth));
        self.in_flight = Some(InFlight {
            idx,
            views: n,
            truth,
            mapped,
        });
        Ok(())
    }

    /// Wait for the render begun last and read its images back (nothing begun: no images).
    pub fn finish(&mut self) -> Result<Vec<View>, RenderError> {
        let Some(f) = self.in_flight.take() else {
            return Ok(Vec::new());
        };
        let per_view = targets(f.truth);
        self.device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(f.idx),
                timeout: None,
            })
            .map_err(|e| RenderError::Device(e.to_string()))?;
        for _ in 0..per_view * f.views {
            f.mapped
                .recv()
                .map_err(|e| RenderError::Device(e.to_string()))?
                .map_err(|e| RenderError::Device(e.to_string()))?;
        }
        let (w, h) = (self.intrinsics.width, self.intrinsics.height);
        self.views[..f.views]
            .iter()
            .map(|view| read_view(view, w, h, f.truth, per_view))
            .collect()
    }

    /// Refuse more poses than views made, or moving boxes beyond the dynamic buffers' room.
    fn check_room(&mut self, poses: usize, dynamic: &Mesh) -> Result<(), RenderError> {
        if poses > self.views.len() {
            return Err(RenderError::Device(format!(
                "{} views asked, {} made",
                poses,
                self.views.len()
            )));
        }
        // More moving boxes than made room for (large ones, or boxes dropped into a running
        // world): grow the dynamic buffers to fit them.
        let need = dynamic
            .vertices
            .len()
            .div_ceil(MOVER_VERTICES)
            .max(dynamic.indices.len().div_ceil(MOVER_INDICES));
        if need > self.dynamic_capacity {
            let cap = need.max(2 * self.dynamic_capacity);
            (self.dynamic_vertices, self.dynamic_indices) = dynamic_buffers(&self.device, cap);
            self.dynamic_capacity = cap;
        }
        Ok(())
    }

    /// Write the moving boxes into the dynamic buffers, if there are any.
    fn upload_dynamic(&self, dynamic: &Mesh) {
        if !dynamic.indices.is_empty() {
            self.queue.write_buffer(
                &self.dynamic_vertices,
                0,
                bytemuck::cast_slice(&dynamic.vertices),
            );
            self.queue.write_buffer(
                &self.dynamic_indices,
                0,
                bytemuck::cast_slice(&dynamic.indices),
            );
        }
    }

    /// Write one view's uniforms for the camera at `pose` (`camera_from_world`).
    fn write_uniforms(&self, view: &Targets, proj: &Matrix4<f64>, pose: &Isometry3<f64>) {
        let cam = pose.to_homogeneous();
        let u = Uniforms {
            clip_from_world: to_cols(&(proj * cam)),
            camera_from_world: to_cols(&cam),
            lamps: self.lamps,
            key: [0.35, 0.25, 0.9, 0.45],
            ambient: [0.3, 0.0, 0.0, 0.0],
        };
        self.queue
            .write_buffer(&view.uniforms, 0, bytemuck::bytes_of(&u));
    }

    /// Encode one view's render pass: clear the targets, draw the static scene and the movers;
    /// into the gray target alone without `truth`.
    fn encode_pass(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        view: &Targets,
        dynamic: &Mesh,
        truth: bool,
    ) {
        let tv = |t: &wgpu::Texture| t.create_view(&wgpu::TextureViewDescriptor::default());
        let (gv, dv, iv, zv) = (
            tv(&view.gray),
            tv(&view.depth),
            tv(&view.ids),
            tv(&view.zbuf),
        );
        let clear = |c| wgpu::Operations {
            load: wgpu::LoadOp::Clear(c),
            store: wgpu::StoreOp::Store,
        };
        let colour = [
            Some(wgpu::RenderPassColorAttachment {
                view: &gv,
                depth_slice: None,
                resolve_target: None,
                ops: clear(wgpu::Color {
                    r: 0.0,
                    g: 0.0,
                    b: 0.0,
                    a: 1.0,
                }),
            }),
            Some(wgpu::RenderPassColorAttachment {
                view: &dv,
                depth_slice: None,
                resolve_target: None,
                ops: clear(wgpu::Color::TRANSPARENT),
            }),
            Some(wgpu::RenderPassColorAttachment {
                view: &iv,
                depth_slice: None,
                resolve_target: None,
                ops: clear(wgpu::Color::TRANSPARENT),
            }),
        ];
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("scene"),
            color_attachments: &colour[..targets(truth)],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &zv,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Store,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(if truth {
            &self.pipeline
        } else {
            &self.gray_pipeline
        });
        pass.set_bind_group(0, &view.bind_group, &[]);
        pass.set_vertex_buffer(0, self.static_vertices.slice(..));
        pass.set_index_buffer(self.static_indices.slice(..), wgpu::IndexFormat::Uint32);
        if self.static_count > 0 {
            pass.draw_indexed(0..self.static_count, 0, 0..1);
        }
        if !dynamic.indices.is_empty() {
            pass.set_vertex_buffer(0, self.dynamic_vertices.slice(..));
            pass.set_index_buffer(self.dynamic_indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..dynamic.indices.len() as u32, 0, 0..1);
        }
    }

    /// Encode the copies of one view's gray target, and with `truth` its depth and id targets,
    /// into its readback buffers.
    fn encode_copies(&self, encoder: &mut wgpu::CommandEncoder, view: &Targets, truth: bool) {
        let (w, h) = (self.intrinsics.width, self.intrinsics.height);
        let extent = wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        };
        let copies = [
            (&view.gray, &view.readback[0], 1),
            (&view.depth, &view.readback[1], 4),
            (&view.ids, &view.readback[2], 4),
        ];
        for &(tex, buf, bpp) in &copies[..targets(truth)] {
            encoder.copy_texture_to_buffer(
                tex.as_image_copy(),
                wgpu::TexelCopyBufferInfo {
                    buffer: buf,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(padded_row(w, bpp)),
                        rows_per_image: Some(h),
                    },
                },
                extent,
            );
        }
    }

    /// Ask for the first `per_view` readback buffers of the first `n` views to be mapped once
    /// the submission that fills them is done; each mapping reports on the channel returned.
    fn map_readbacks(&self, n: usize, per_view: usize) -> std::sync::mpsc::Receiver<MapResult> {
        let (tx, rx) = std::sync::mpsc::channel();
        for view in &self.views[..n] {
            for b in view.readback.iter().take(per_view) {
                let tx = tx.clone();
                b.slice(..).map_async(wgpu::MapMode::Read, move |r| {
                    let _ = tx.send(r);
                });
            }
        }
        rx
    }
}

/// Instance, adapter and device, checked against the image size; also the adapter's name.
fn open_device(
    intrinsics: &Intrinsics,
) -> Result<(wgpu::Device, wgpu::Queue, String), RenderError> {
    // No API validation (wgpu turns it on in debug builds, which the test profile is): it
    // costs several milliseconds a frame on lavapipe. WGPU_VALIDATION=1 turns it back on.
    // Backends: Vulkan, Metal or DX12 unless WGPU_BACKEND says otherwise. Never GL by
    // default: through EGL it cannot render to R32Float or copy depth (STACK.md).
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.flags = wgpu::InstanceFlags::empty();
    desc.backends = wgpu::Backends::PRIMARY;
    let instance = wgpu::Instance::new(desc.with_env());
    let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::HighPerformance,
        force_fallback_adapter: false,
        compatible_surface: None,
        apply_limit_buckets: false,
    }))
    .map_err(|e| RenderError::NoAdapter(e.to_string()))?;
    let info = adapter.get_info();
    let adapter_name = format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type);
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("agv"),
        required_features: wgpu::Features::empty(),
        required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
        ..Default::default()
    }))
    .map_err(|e| RenderError::Device(e.to_string()))?;
    if intrinsics.width > device.limits().max_texture_dimension_2d
        || intrinsics.height > device.limits().max_texture_dimension_2d
    {
        return Err(RenderError::Device(format!(
            "{} x {} images exceed this adapter's texture limit {}",
            intrinsics.width,
            intrinsics.height,
            device.limits().max_texture_dimension_2d
        )));
    }
    Ok((device, queue, adapter_name))
}

/// The material texture array, uploaded with its mips, its array view and its sampler.
fn material_textures(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
) -> Result<(wgpu::TextureView, wgpu::Sampler), RenderError> {
    // Material textures: one array layer each, with a full mip chain (box filtered).
    let mips = TEXTURE_SIZE.ilog2() + 1;
    let albedo = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("albedo"),
        size: wgpu::Extent3d {
            width: TEXTURE_SIZE,
            height: TEXTURE_SIZE,
            depth_or_array_layers: ALL.len() as u32,
        },
        mip_level_count: mips,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::R8Unorm,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    });
    for (layer, m) in ALL.iter().enumerate() {
        let img = image::load_from_memory_with_format(m.png(), image::ImageFormat::Png)
            .map_err(|e| RenderError::Asset(format!("texture {}: {e}", m.name())))?
            .to_luma8();
        if img.width() != TEXTURE_SIZE || img.height() != TEXTURE_SIZE {
            return Err(RenderError::Asset(format!(
                "texture {} must be {TEXTURE_SIZE} px square",
                m.name()
            )));
        }
        upload_mip_chain(queue, &albedo, layer as u32, mips, img.into_raw());
    }
    let albedo_view = albedo.create_view(&wgpu::TextureViewDescriptor {
        dimension: Some(wgpu::TextureViewDimension::D2Array),
        ..Default::default()
    });
    let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
        label: Some("albedo"),
        address_mode_u: wgpu::AddressMode::Repeat,
        address_mode_v: wgpu::AddressMode::Repeat,
        address_mode_w: wgpu::AddressMode::Repeat,
        mag_filter: wgpu::FilterMode::Linear,
        min_filter: wgpu::FilterMode::Linear,
        mipmap_filter: wgpu::MipmapFilterMode::Linear,
        anisotropy_clamp: 1,
        ..Default::default()
    });
    Ok((albedo_view, sampler))
}

/// Write `level` (TEXTURE_SIZE px square) and its `mips - 1` box-filtered halvings into
/// array layer `layer` of `albedo`.
fn upload_mip_chain(
    queue: &wgpu::Queue,
    albedo: &wgpu::Texture,
    layer: u32,
    mips: u32,
    mut level: Vec<u8>,
) {
    let mut size = TEXTURE_SIZE;
    for mip in 0..mips {
        queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: albedo,
                mip_level: mip,
                origin: wgpu::Origin3d {
                    x: 0,
                    y: 0,
                    z: layer,
                },
                aspect: wgpu::TextureAspect::All,
            },
            &level,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(size),
                rows_per_image: Some(size),
            },
            wgpu::Extent3d {
                width: size,
                height: size,
                depth_or_array_layers: 1,
            },
        );
        if size > 1 {
            let half = size / 2;
            let s = size as usize;
            level = (0..(half * half) as usize)
                .map(|k| {
                    let (x, y) = (2 * (k % half as usize), 2 * (k / half as usize));
                    let sum = level[y * s + x] as u32
                        + level[y * s + x + 1] as u32
                        + level[(y + 1) * s + x] as u32
                        + level[(y + 1) * s + x + 1] as u32;
                    ((sum + 2) / 4) as u8
                })
                .collect();
            size = half;
        }
    }
}

/// The scene's bind group layout: uniforms, material texture array, sampler.
fn scene_bind_group_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("scene"),
        entries: &[
            wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            },
            wgpu::BindGroupLayoutEntry {
                binding: 1,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Float { filterable: true },
                    view_dimension: wgpu::TextureViewDimension::D2Array,
                    multisampled: false,
                },
                count: None,
            },
            wgpu::BindGroupLayoutEntry {
                binding: 2,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                count: None,
            },
        ],
    })
}

/// Colour targets drawn and read back: gray, depth and ids with `truth`, gray alone without.
fn targets(truth: bool) -> usize {
    if truth { 3 } else { 1 }
}

/// The scene pipeline: its layout, the shader, and gray, depth and id targets with a z-buffer
/// (with `truth`), or the gray target alone.
fn scene_pipeline(
    device: &wgpu::Device,
    bgl: &wgpu::BindGroupLayout,
    truth: bool,
) -> wgpu::RenderPipeline {
    let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("scene"),
        bind_group_layouts: &[Some(bgl)],
        immediate_size: 0,
    });
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("scene"),
        source: wgpu::ShaderSource::Wgsl(include_str!("shader.wgsl").into()),
    });
    let attrs = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x2, 3 => Uint32, 4 => Uint32];
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("scene"),
        layout: Some(&layout),
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs_main"),
            compilation_options: Default::default(),
            buffers: &[Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<Vertex>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &attrs,
            })],
        },
        // Every mesh is closed solids seen from outside (a solid off the floor has its
        // underside) and the floor from above, so the back faces are hidden: culling them
        // saves lavapipe their rasterisation and their shading where they come first, and at
        // a solid's edges, where a back face tied with a front face in depth, the front face
        // is now the one seen.
        primitive: wgpu::PrimitiveState {
            cull_mode: Some(wgpu::Face::Back),
            ..Default::default()
        },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: wgpu::TextureFormat::Depth32Float,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::Less),
            stencil: wgpu::StencilState::default(),
            bias: wgpu::DepthBiasState::default(),
        }),
        multisample: wgpu::MultisampleState::default(),
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some(if truth { "fs_main" } else { "fs_gray" }),
            compilation_options: Default::default(),
            targets: &[
                Some(wgpu::TextureFormat::R8Unorm.into()),
                Some(wgpu::TextureFormat::R32Float.into()),
                Some(wgpu::TextureFormat::R32Uint.into()),
            ][..targets(truth)],
        }),
        multiview_mask: None,
        cache: None,
    })
}

/// The static scene's vertex and index buffers.
fn static_buffers(device: &wgpu::Device, scene: &Mesh) -> (wgpu::Buffer, wgpu::Buffer) {
    // Buffers may not be empty: a bare renderer gets one unused vertex and index.
    let vertices = if scene.vertices.is_empty() {
        vec![Vertex::zeroed_vertex()]
    } else {
        scene.vertices.clone()
    };
    let indices = if scene.indices.is_empty() {
        vec![0u32]
    } else {
        scene.indices.clone()
    };
    let static_vertices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("static vertices"),
        contents: bytemuck::cast_slice(&vertices),
        usage: wgpu::BufferUsages::VERTEX,
    });
    let static_indices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("static indices"),
        contents: bytemuck::cast_slice(&indices),
        usage: wgpu::BufferUsages::INDEX,
    });
    (static_vertices, static_indices)
}

/// Vertex and index buffers with room for `dynamic_capacity` movers.
fn dynamic_buffers(device: &wgpu::Device, dynamic_capacity: usize) -> (wgpu::Buffer, wgpu::Buffer) {
    let dynamic_vertices = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("dynamic vertices"),
        size: (dynamic_capacity * MOVER_VERTICES * std::mem::size_of::<Vertex>()) as u64,
        usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let dynamic_indices = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("dynamic indices"),
        size: (dynamic_capacity * MOVER_INDICES * 4) as u64,
        usage: wgpu::BufferUsages::INDEX | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    (dynamic_vertices, dynamic_indices)
}

/// One camera's uniforms, bind group, render targets and readback buffers.
fn view_targets(
    device: &wgpu::Device,
    bgl: &wgpu::BindGroupLayout,
    albedo_view: &wgpu::TextureView,
    sampler: &wgpu::Sampler,
    w: u32,
    h: u32,
) -> Targets {
    let target = |label: &str, format| {
        device.create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size: wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        })
    };
    let readback = |bpp: u32| {
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: (padded_row(w, bpp) * h) as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    };
    let uniforms = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("uniforms"),
        size: std::mem::size_of::<Uniforms>() as u64,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("scene"),
        layout: bgl,
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: uniforms.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: wgpu::BindingResource::TextureView(albedo_view),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: wgpu::BindingResource::Sampler(sampler),
            },
        ],
    });
    Targets {
        gray: target("gray", wgpu::TextureFormat::R8Unorm),
        depth: target("depth", wgpu::TextureFormat::R32Float),
        ids: target("ids", wgpu::TextureFormat::R32Uint),
        zbuf: target("zbuf", wgpu::TextureFormat::Depth32Float),
        uniforms,
        bind_group,
        readback: [readback(1), readback(4), readback(4)],
    }
}

/// The mapped contents of a readback buffer with the row padding stripped.
fn strip(b: &wgpu::Buffer, w: u32, h: u32, bpp: u32) -> Result<Vec<u8>, RenderError> {
    let data = b
        .slice(..)
        .get_mapped_range()
        .map_err(|e| RenderError::Device(e.to_string()))?;
    let row = padded_row(w, bpp) as usize;
    let tight = (w * bpp) as usize;
    let mut v = Vec::with_capacity(tight * h as usize);
    for y in 0..h as usize {
        v.extend_from_slice(&data[y * row..y * row + tight]);
    }
    Ok(v)
}

/// Read one view's mapped buffers (gray, and depth and ids with `truth`) and unmap them.
fn read_view(
    view: &Targets,
    w: u32,
    h: u32,
    truth: bool,
    per_view: usize,
) -> Result<View, RenderError> {
    let gray = strip(&view.readback[0], w, h, 1)?;
    let (depth, ids) = if truth {
        let depth: Vec<f32> = strip(&view.readback[1], w, h, 4)?
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        let ids: Vec<u32> = strip(&view.readback[2], w, h, 4)?
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        (depth, ids)
    } else {
        (Vec::new(), Vec::new())
    };
    for b in view.readback.iter().take(per_view) {
        b.unmap();
    }
    Ok(View {
        width: w,
        height: h,
        gray,
        depth,
        ids,
    })
}
