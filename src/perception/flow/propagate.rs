//! Propagation of the corners' full flow along the contours between them (seed §6): Hildreth's
//! scheme, Gong & Brady's second-order one and Gong, Brady & Wang's wave–diffusion, behind one
//! interface.

use crate::perception::edges::Contour;
use crate::perception::simd;

/// What two frames measured at the edgels of one contour: the normal flow (the first-order
/// motion constraint) and, for the second-order scheme, the tangential component where the
/// contour bends. Both from [`super::NormalFlow`].
#[derive(Debug, Clone, Copy)]
pub struct Measured<'a> {
    /// The normal flow along each edgel's unit gradient (pixels a frame), NaN where unknown.
    pub normal: &'a [f32],
    /// Gong & Brady's second-order measurement at each edgel, or empty where not computed.
    pub tangential: &'a [Tangential],
}

impl<'a> Measured<'a> {
    /// The normal flow alone.
    pub fn normal(normal: &'a [f32]) -> Measured<'a> {
        Measured {
            normal,
            tangential: &[],
        }
    }
}

/// The second-order constraint of Gong & Brady (1990) at an edgel. Differentiating the motion
/// constraint ∇I·μ + I_t = 0 along the unit tangent t (μ locally constant) gives
/// tᵀHμ + ∇I_t·t = 0, H the image's Hessian; with μ = μ⊥n + μᵀt that is
/// μᵀ (tᵀHt) = −(∇I_t·t + μ⊥ tᵀHn). Where the contour bends, tᵀHt (−curvature x gradient) is
/// large and this fixes the tangential component the first-order constraint cannot see; on a
/// straight edge it is zero and says nothing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tangential {
    /// μᵀ, the flow along the tangent t = (−ny, nx), pixels a frame (NaN where unknown).
    pub value: f32,
    /// tᵀHt, gray levels / px²: the constraint's conditioning.
    pub bend: f32,
}

/// Full flow along a contour from what the frames measured there and the full flow known at
/// some of its points (the corners on it): the second step of the seed's edge-based flow. One
/// interface for the three schemes.
pub trait Propagation: Send {
    /// The scheme's name, as `agv flow --method` spells it.
    fn name(&self) -> &'static str;

    /// The Gaussian scale at which the scheme wants the second-order measurement
    /// ([`Measured::tangential`]), if it uses one.
    fn second_order_scale(&self) -> Option<f32> {
        None
    }

    /// The flow (u, v) at every edgel of `contour`, given the measurements and `fixed`
    /// (edgel index, full flow) pairs. Returns the flow and the iterations used (sweeps or wave
    /// steps).
    fn propagate(
        &self,
        contour: &Contour,
        measured: Measured<'_>,
        fixed: &[(usize, (f32, f32))],
    ) -> (Vec<(f32, f32)>, usize);
}

/// The names of the schemes, for `--method` and world files.
pub const METHODS: [&str; 3] = ["wave", "hildreth", "gong-brady"];

/// Which propagation scheme: parsed once from a file or the command line (by the names of
/// [`METHODS`]), then passed around as this.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FlowMethod {
    /// The wave–diffusion scheme, `wave`.
    Wave,
    /// Hildreth's (1984) smoothest flow, `hildreth`.
    Hildreth,
    /// Gong & Brady's second-order scheme, `gong-brady`.
    GongBrady,
}

impl FlowMethod {
    /// Every scheme, in the order of [`METHODS`].
    pub const ALL: [FlowMethod; 3] = [
        FlowMethod::Wave,
        FlowMethod::Hildreth,
        FlowMethod::GongBrady,
    ];

    /// The name files and the command line use.
    pub fn name(self) -> &'static str {
        match self {
            FlowMethod::Wave => "wave",
            FlowMethod::Hildreth => "hildreth",
            FlowMethod::GongBrady => "gong-brady",
        }
    }

    /// The scheme with its default parameters.
    pub fn build(self) -> Box<dyn Propagation + Send> {
        match self {
            FlowMethod::Wave => Box::new(WaveDiffusion::default()),
            FlowMethod::Hildreth => Box::new(Hildreth::default()),
            FlowMethod::GongBrady => Box::new(GongBrady::default()),
        }
    }
}

impl std::fmt::Display for FlowMethod {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for FlowMethod {
    type Err = String;

    fn from_str(s: &str) -> Result<FlowMethod, String> {
        FlowMethod::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                format!(
                    "unknown optic-flow method `{s}`; use one of: {}",
                    METHODS.join(", ")
                )
            })
    }
}

/// A scheme by name (one of [`METHODS`]) with its default parameters.
pub fn method_by_name(name: &str) -> Option<Box<dyn Propagation + Send>> {
    name.parse::<FlowMethod>().ok().map(FlowMethod::build)
}

/// Hildreth (1984): the flow μ(s) minimising ∮ (∂μₓ/∂s)² + (∂μᵧ/∂s)² + λ (μ·n − μ⊥)² ds,
/// discretised on the edgels (the arclength between neighbours as ds) and solved by Gauss–Seidel
/// sweeps, each edgel's 2 x 2 system at a time, from the normal flow alone until no edgel moves
/// by more than `tolerance`. The seed's point: the constraint spreads by diffusion, so the sweeps
/// needed grow with the square of the contour's length.
#[derive(Debug, Clone, PartialEq)]
pub struct Hildreth {
    /// Weight of the normal-flow term against smoothness (per px²).
    pub lambda: f32,
    /// Stop sweeping when no flow moves by more than this, pixels per frame.
    pub tolerance: f32,
    /// Most Gauss–Seidel sweeps per contour.
    pub max_iterations: usize,
}

impl Default for Hildreth {
    fn default() -> Self {
        Hildreth {
            lambda: 1.0,
            tolerance: 1e-4,
            max_iterations: 100_000,
        }
    }
}

impl Propagation for Hildreth {
    fn name(&self) -> &'static str {
        "hildreth"
    }

    fn propagate(
        &self,
        contour: &Contour,
        measured: Measured<'_>,
        fixed: &[(usize, (f32, f32))],
    ) -> (Vec<(f32, f32)>, usize) {
        self.sweep(contour, measured.normal, fixed, |_, moved| {
            moved < self.tolerance
        })
    }
}

impl Hildreth {
    /// The Gauss–Seidel sweeps until `stop(flow, largest change of the sweep)` says so (or
    /// `max_iterations`): `propagate` stops when nothing moves by `tolerance`; a study of the
    /// convergence can stop on the error against a known flow instead.
    pub fn sweep(
        &self,
        contour: &Contour,
        normal: &[f32],
        fixed: &[(usize, (f32, f32))],
        stop: impl FnMut(&[(f64, f64)], f32) -> bool,
    ) -> (Vec<(f32, f32)>, usize) {
        gauss_seidel(
            contour,
            Measured::normal(normal),
            fixed,
            [self.lambda, 0.0, 1.0],
            self.max_iterations,
            stop,
        )
    }
}

/// Gong & Brady (1990): Hildreth's functional with the second-order constraint added,
/// ∮ (∂μₓ/∂s)² + (∂μᵧ/∂s)² + λ (μ·n − μ⊥)² + β w(s) (μ·t − μᵀ)² ds, μᵀ from [`Tangential`].
/// The seed prints the weight garbled ("det H / ε"); read here as the constraint's conditioning,
/// w = b² / (b² + ε²) with b = tᵀHt, so it is near 1 where the contour bends clearly above the
/// noise of the second derivatives and near 0 on straight stretches. Each bend then anchors the
/// tangential flow as a corner does, and the distance the smoothness has to carry it (hence the
/// sweeps) shrinks: the seed's "reduce substantially the computation time of Hildreth's
/// algorithm". Solved by the same Gauss–Seidel sweeps as [`Hildreth`]. The measurement itself
/// ([`super::NormalFlow::tangential`]) is taken at the coarser scale `sigma`.
#[derive(Debug, Clone, PartialEq)]
pub struct GongBrady {
    /// Weight of the normal-flow term against smoothness (per px²), as in [`Hildreth`].
    pub lambda: f32,
    /// The Gaussian scale of the second-order measurement, pixels. Coarser than the edges'
    /// (1): its Taylor expansion is in the displacement against the scale, and at σ 1 the
    /// neglected terms leave the tangential component 0.14 px out on a translating disc, at
    /// σ 2 0.024 px and at σ 3 0.017 px
    /// (`gong_brady_measures_the_tangential_flow_where_the_contour_bends`). On rendered frames
    /// the error of a measurement is about 0.25 / |tᵀHt| px at σ 2 (aliasing and texture, not
    /// sensor noise), so σ 3 with `epsilon` 2 gave the best flow (docs/BENCHMARKS.md).
    pub sigma: f32,
    /// Weight of the second-order term (per px²).
    pub beta: f32,
    /// The |tᵀHt| (gray levels / px²) at which the second-order term has half its weight: below
    /// it the measurement's error grows as 1/|tᵀHt|.
    pub epsilon: f32,
    /// Stop sweeping when no flow moves by more than this, pixels per frame.
    pub tolerance: f32,
    /// Most Gauss–Seidel sweeps per contour.
    pub max_iterations: usize,
}

impl Default for GongBrady {
    fn default() -> Self {
        GongBrady {
            lambda: 1.0,
            sigma: 3.0,
            beta: 1.0,
            epsilon: 2.0,
            tolerance: 1e-4,
            max_iterations: 100_000,
        }
    }
}

impl Propagation for GongBrady {
    fn name(&self) -> &'static str {
        "gong-brady"
    }

    fn second_order_scale(&self) -> Option<f32> {
        Some(self.sigma)
    }

    fn propagate(
        &self,
        contour: &Contour,
        measured: Measured<'_>,
        fixed: &[(usize, (f32, f32))],
    ) -> (Vec<(f32, f32)>, usize) {
        self.sweep(contour, measured, fixed, |_, moved| moved < self.tolerance)
    }
}

impl GongBrady {
    /// As [`Hildreth::sweep`], with the second-order term.
    pub fn sweep(
        &self,
        contour: &Contour,
        measured: Measured<'_>,
        fixed: &[(usize, (f32, f32))],
        stop: impl FnMut(&[(f64, f64)], f32) -> bool,
    ) -> (Vec<(f32, f32)>, usize) {
        gauss_seidel(
            contour,
            measured,
            fixed,
            [self.lambda, self.beta, self.epsilon],
            self.max_iterations,
            stop,
        )
    }
}

/// Gauss–Seidel on the discretised functional of Hildreth (`weights` [λ, 0, _]) or Gong & Brady
/// ([λ, β, ε]): each edgel's 2 x 2 system (Σ 1/ds_j I + λ ds̄ n nᵀ + β w ds̄ t tᵀ) μ_i =
/// Σ μ_j / ds_j + λ ds̄ μ⊥ n + β w ds̄ μᵀ t over its neighbours j, from the normal flow alone
/// (and the fixed corners), until `stop` or `max_iterations`.
fn gauss_seidel(
    contour: &Contour,
    measured: Measured<'_>,
    fixed: &[(usize, (f32, f32))],
    [lambda, beta, epsilon]: [f32; 3],
    max_iterations: usize,
    mut stop: impl FnMut(&[(f64, f64)], f32) -> bool,
) -> (Vec<(f32, f32)>, usize) {
    let es = &contour.edgels;
    let n = es.len();
    let normal = measured.normal;
    // In f64: on a contour of thousands of edgels a sweep changes the slow modes by less than
    // an f32's resolution, and f32 sweeps stall short of convergence.
    let mut mu: Vec<(f64, f64)> = es
        .iter()
        .zip(normal)
        .map(|(e, &m)| {
            if m.is_finite() {
                ((m * e.nx) as f64, (m * e.ny) as f64)
            } else {
                (0.0, 0.0)
            }
        })
        .collect();
    let mut is_fixed = vec![false; n];
    for &(i, f) in fixed {
        if i < n {
            mu[i] = (f.0 as f64, f.1 as f64);
            is_fixed[i] = true;
        }
    }
    let out = |mu: &[(f64, f64)]| -> Vec<(f32, f32)> {
        mu.iter().map(|m| (m.0 as f32, m.1 as f32)).collect()
    };
    if n < 2 {
        return (out(&mu), 0);
    }
    // The second-order data per edgel: (weight β w, μᵀ), zero weight where absent.
    let second: Vec<(f32, f32)> = (0..n)
        .map(|i| match measured.tangential.get(i) {
            Some(t) if beta > 0.0 && t.value.is_finite() => {
                let b2 = t.bend * t.bend;
                (beta * b2 / (b2 + epsilon * epsilon), t.value)
            }
            _ => (0.0, 0.0),
        })
        .collect();
    // Per edgel, what does not change between sweeps: its neighbours with their weights
    // 1/ds, and the inverse of its 2 x 2 matrix and the data part of its right-hand side.
    let gap = |i: usize, j: usize| {
        ((es[i].x - es[j].x) as f64)
            .hypot((es[i].y - es[j].y) as f64)
            .max(1e-3)
    };
    let none = usize::MAX;
    struct Row {
        nb: [(usize, f64); 2],
        inv: [f64; 3],
        b0: (f64, f64),
    }
    let rows: Vec<Row> = (0..n)
        .map(|i| {
            let prev = if i > 0 {
                i - 1
            } else if contour.closed {
                n - 1
            } else {
                none
            };
            let next = if i + 1 < n {
                i + 1
            } else if contour.closed {
                0
            } else {
                none
            };
            let mut nb = [(0usize, 0.0f64); 2];
            let (mut a, mut ds) = (0.0f64, 0.0f64);
            for (slot, j) in nb.iter_mut().zip([prev, next]) {
                if j != none {
                    let d = gap(i, j);
                    *slot = (j, 1.0 / d);
                    a += 1.0 / d;
                    ds += 0.5 * d;
                }
            }
            let (nx, ny) = (es[i].nx as f64, es[i].ny as f64);
            let (tx, ty) = (-ny, nx);
            let m = normal[i];
            let l = if m.is_finite() {
                lambda as f64 * ds
            } else {
                0.0
            };
            let m = if m.is_finite() { m as f64 } else { 0.0 };
            let (g, tau) = (second[i].0 as f64 * ds, second[i].1 as f64);
            let (sxx, sxy, syy) = (
                a + l * nx * nx + g * tx * tx,
                l * nx * ny + g * tx * ty,
                a + l * ny * ny + g * ty * ty,
            );
            let det = sxx * syy - sxy * sxy;
            Row {
                nb,
                inv: [syy / det, -sxy / det, sxx / det],
                b0: (l * m * nx + g * tau * tx, l * m * ny + g * tau * ty),
            }
        })
        .collect();
    for it in 1..=max_iterations {
        let mut moved = 0.0f64;
        for (i, row) in rows.iter().enumerate() {
            if is_fixed[i] {
                continue;
            }
            // (Σ 1/ds_j I + data) μ_i = Σ μ_j / ds_j + data, over the neighbours j.
            let (mut bx, mut by) = row.b0;
            for &(j, w) in &row.nb {
                if w > 0.0 {
                    bx += w * mu[j].0;
                    by += w * mu[j].1;
                }
            }
            let [ixx, ixy, iyy] = row.inv;
            let new = (ixx * bx + ixy * by, ixy * bx + iyy * by);
            let (dx, dy) = (new.0 - mu[i].0, new.1 - mu[i].1);
            moved = moved.max(dx * dx + dy * dy);
            mu[i] = new;
        }
        if stop(&mu, moved.sqrt() as f32) {
            return (out(&mu), it);
        }
    }
    (out(&mu), max_iterations)
}

/// Gong, Brady & Wang's wave–diffusion (after Scott et al. 1988): each corner's full flow is
/// sent along the contour both ways at one edgel a step, half its strength each way; each step
/// the two travelling fields are smoothed by a small Gaussian ([1 2 1] / 4, the coupled
/// diffusion) and damped by `decay` (the wave does not conserve its value, so nearer corners
/// weigh more); a wave stops at the next corner or the contour's end. Every edgel keeps the
/// strength-weighted sum of what passes it; its flow is then its normal flow plus the tangential
/// component of that weighted corner flow (the whole weighted corner flow where no normal flow
/// was measured). The steps needed are the arclength between adjacent corners (and the
/// diffusion's tail), not its square as Hildreth's sweeps. Since no wave crosses a corner, the
/// stretches between corners are independent: each is run on its own for as long as its waves
/// live, so serially the cost is the sum over stretches of length x steps, and on one processor
/// an edgel (the Transputer implementation the seed cites) it is the steps. Edgels that no wave
/// reaches (a contour without corners) keep the normal flow alone.
#[derive(Debug, Clone, PartialEq)]
pub struct WaveDiffusion {
    /// Damping a step: a corner's weight at d edgels is about decay^d.
    pub decay: f32,
}

impl Default for WaveDiffusion {
    fn default() -> Self {
        WaveDiffusion { decay: 0.97 }
    }
}

impl Propagation for WaveDiffusion {
    fn name(&self) -> &'static str {
        "wave"
    }

    fn propagate(
        &self,
        contour: &Contour,
        measured: Measured<'_>,
        fixed: &[(usize, (f32, f32))],
    ) -> (Vec<(f32, f32)>, usize) {
        let normal = measured.normal;
        let (received, steps) = self.waves(contour, fixed);
        let flow = contour
            .edgels
            .iter()
            .enumerate()
            .map(|(i, e)| {
                if let Some(&(_, f)) = fixed.iter().find(|(j, _)| *j == i) {
                    return f;
                }
                let r = received[i];
                let m = normal[i];
                if r[0] <= 0.0 {
                    // No wave here: the normal flow alone.
                    let m = if m.is_finite() { m } else { 0.0 };
                    return (m * e.nx, m * e.ny);
                }
                let (u, v) = ((r[1] / r[0]) as f32, (r[2] / r[0]) as f32);
                if !m.is_finite() {
                    return (u, v);
                }
                let (tx, ty) = (-e.ny, e.nx);
                let tau = u * tx + v * ty;
                (m * e.nx + tau * tx, m * e.ny + tau * ty)
            })
            .collect();
        (flow, steps)
    }
}

impl WaveDiffusion {
    /// What each edgel received, (Σ strength, Σ strength·u, Σ strength·v), and the steps the
    /// longest-lived wave took.
    fn waves(&self, contour: &Contour, fixed: &[(usize, (f32, f32))]) -> (Vec<[f64; 3]>, usize) {
        self.waves_on(contour, fixed, simd::best_path())
    }

    /// [`Self::waves`] with each step's loops compiled for `path` (the same bits on every one).
    fn waves_on(
        &self,
        contour: &Contour,
        fixed: &[(usize, (f32, f32))],
        path: simd::Path,
    ) -> (Vec<[f64; 3]>, usize) {
        let n = contour.edgels.len();
        let mut received = vec![[0.0f64; 3]; n];
        let mut corners: Vec<(usize, (f32, f32))> =
            fixed.iter().copied().filter(|&(i, _)| i < n).collect();
        corners.sort_by_key(|c| c.0);
        corners.dedup_by_key(|c| c.0);
        if corners.is_empty() {
            return (received, 0);
        }
        let mut bufs = WaveBufs::default();
        let mut idx = Vec::new();
        let mut steps = 0;
        let mut run = |idx: &[usize], emit: (f32, f32), received: &mut [[f64; 3]]| {
            steps = steps.max(self.wave(idx, emit, received, &mut bufs, path));
        };
        let m = corners.len();
        for k in 0..m {
            let (a, fa) = corners[k];
            // The stretch after corner a: up to the next corner (wrapping on a closed contour),
            // or the contour's end.
            idx.clear();
            let far = if k + 1 < m {
                idx.extend(a + 1..corners[k + 1].0);
                Some(corners[k + 1].1)
            } else if contour.closed {
                idx.extend((a + 1..n).chain(0..corners[0].0));
                Some(corners[0].1)
            } else {
                idx.extend(a + 1..n);
                None
            };
            run(&idx, fa, &mut received);
            if let Some(fb) = far {
                idx.reverse();
                run(&idx, fb, &mut received);
            }
        }
        if !contour.closed {
            // The stretch before the first corner: its wave runs towards the start.
            idx.clear();
            idx.extend((0..corners[0].0).rev());
            run(&idx, corners[0].1, &mut received);
        }
        (received, steps)
    }

    /// One wave sent from a corner just before `idx[0]` along the stretch `idx` (the edgels in
    /// the order it travels, the next corner or the contour's end after the last): advected an
    /// edgel a step and damped, then diffused by [1 2 1] / 4 within the stretch (renormalised at
    /// its ends); added into `received` every step. Returns the steps it lived.
    ///
    /// The wave is linear in what the corner emits, and its strength (the first component)
    /// does not depend on the corner's flow at all: the other two components are that strength
    /// times u and v, step by step, and so is what the stretch receives. What a wave leaves
    /// along a stretch therefore depends only on the stretch's length (and the decay):
    /// [`wave_kernel`] computes it once per length, and each wave is that times (1, u, v). The
    /// same sums as stepping the three fields, in another order (within 1e-12 of them, as the
    /// tests check).
    fn wave(
        &self,
        idx: &[usize],
        (u, v): (f32, f32),
        received: &mut [[f64; 3]],
        bufs: &mut WaveBufs,
        path: simd::Path,
    ) -> usize {
        if idx.is_empty() {
            return 0;
        }
        let kernel = wave_kernel(self.decay, idx.len(), bufs, path);
        let (u, v) = (u as f64, v as f64);
        for (&i, &g) in idx.iter().zip(&kernel.received) {
            let r = &mut received[i];
            r[0] += g;
            r[1] += g * u;
            r[2] += g * v;
        }
        kernel.steps
    }
}

/// What one wave leaves along a stretch of some length: at each edgel, in the wave's order, the
/// sum over its steps of its strength there (the half the corner emits included), and the steps
/// it lived.
#[derive(Debug)]
struct WaveKernel {
    received: Vec<f64>,
    steps: usize,
}

/// Kernels kept, by (decay's bits, length), with the values they hold in all: a pure function
/// of its key (the same bits on every SIMD path), so what is kept changes no result.
static WAVE_KERNELS: std::sync::Mutex<(KernelCache, usize)> =
    std::sync::Mutex::new((std::collections::BTreeMap::new(), 0));

/// The kept kernels by (decay's bits, length).
type KernelCache = std::collections::BTreeMap<(u32, usize), std::sync::Arc<WaveKernel>>;

/// At most this many values are kept (8 bytes each: 16 MiB); longer stretches beyond it are
/// computed each time.
const WAVE_KERNEL_VALUES: usize = 1 << 21;

/// The [`WaveKernel`] of a stretch of `len` edgels, from the cache or computed on `bufs` with
/// `path`'s lanes.
fn wave_kernel(
    decay: f32,
    len: usize,
    bufs: &mut WaveBufs,
    path: simd::Path,
) -> std::sync::Arc<WaveKernel> {
    let key = (decay.to_bits(), len);
    let lock = || WAVE_KERNELS.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(k) = lock().0.get(&key) {
        return k.clone();
    }
    let k = std::sync::Arc::new(compute_wave_kernel(decay, len, bufs, path));
    let mut cache = lock();
    if cache.1 + len <= WAVE_KERNEL_VALUES && !cache.0.contains_key(&key) {
        cache.0.insert(key, k.clone());
        cache.1 += len;
    }
    k
}

/// The wave's strength stepped along a stretch of `len` edgels (`len` > 0).
fn compute_wave_kernel(
    decay: f32,
    len: usize,
    bufs: &mut WaveBufs,
    path: simd::Path,
) -> WaveKernel {
    let WaveBufs { field, next, acc } = &mut *bufs;
    for b in [&mut *field, &mut *next, &mut *acc] {
        b.clear();
        b.resize(len, 0.0);
    }
    let decay = decay as f64;
    let steps = match path {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: a path is only chosen after the CPU was checked for it.
        simd::Path::Avx512 => unsafe { wave_steps_avx512(bufs, decay) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        simd::Path::Avx2 => unsafe { wave_steps_avx2(bufs, decay) },
        _ => wave_steps(bufs, decay),
    };
    WaveKernel {
        received: bufs.acc.clone(),
        steps,
    }
}

/// One wave's travelling strength and the next step's, and what its stretch received: plain
/// arrays, so that each step's loops run on the SIMD lanes.
#[derive(Debug, Default)]
struct WaveBufs {
    field: Vec<f64>,
    next: Vec<f64>,
    acc: Vec<f64>,
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn wave_steps_avx512(b: &mut WaveBufs, decay: f64) -> usize {
    wave_steps(b, decay)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn wave_steps_avx2(b: &mut WaveBufs, decay: f64) -> usize {
    wave_steps(b, decay)
}

/// The steps of one wave's strength over its stretch (`b`'s arrays are its length and zero),
/// the corner emitting 0.5: elementwise multiplies, adds and divides only, so the compiler may
/// put them on any lanes and every path gives the same bits.
#[inline(always)]
fn wave_steps(b: &mut WaveBufs, decay: f64) -> usize {
    let WaveBufs { field, next, acc } = b;
    let len = field.len();
    let mut emit = true;
    // The cells that may hold a value: the wave is a compact pulse (cells under 1e-9 of the
    // strength an undiffused pulse would have now do not advect), so each step touches only
    // its span, not the whole stretch. The threshold is relative, so a wave crosses any
    // length however much it has decayed (0.97^5000 is 1e-66: hence f64).
    let (mut lo, mut hi) = (0usize, 0usize);
    let mut peak = 0.5f64;
    let mut t = 0;
    loop {
        // Advect one edgel; the last falls off into the next corner or the end.
        let floor = 1e-9 * peak;
        peak *= decay;
        let top = (hi + 1).min(len);
        // The cells that carry on are those whose source is above the floor.
        let src = &field[lo..top.saturating_sub(1).max(lo)];
        let (mut nlo, mut nhi) = match src.iter().position(|&f| f > floor) {
            Some(first) => {
                let last = src.iter().rposition(|&f| f > floor).unwrap_or(first);
                (lo + 1 + first, lo + 2 + last)
            }
            None => (usize::MAX, 0),
        };
        if top > lo + 1 {
            let (f0, n0) = (&field[lo..top - 1], &mut next[lo + 1..top]);
            for (n, &f) in n0.iter_mut().zip(f0) {
                *n = if f > floor { f * decay } else { 0.0 };
            }
        }
        next[lo] = 0.0;
        if std::mem::take(&mut emit) {
            next[0] = 0.5 * decay;
            nlo = 0;
            nhi = nhi.max(1);
        }
        if nhi == 0 || t > 4 * len + 64 {
            break;
        }
        // The cells [lo, hi) of `field` were the old span; the new values lie in
        // [nlo, nhi) and the diffusion spreads them a cell each way.
        field[lo..hi.min(len)].fill(0.0);
        let (dlo, dhi) = (nlo.saturating_sub(1), (nhi + 1).min(len));
        // The coupled diffusion within the stretch: [1 2 1] / 4 inside, renormalised at its
        // two ends (the weights there sum to 3/4; inside they sum to 1, a division that changes
        // nothing and is left out).
        if len == 1 {
            field[0] = 0.5 * next[0] / 0.5;
        } else {
            let (ilo, ihi) = (dlo.max(1), dhi.min(len - 1));
            if ihi > ilo {
                let out = &mut field[ilo..ihi];
                let (l, c, r) = (
                    &next[ilo - 1..ihi - 1],
                    &next[ilo..ihi],
                    &next[ilo + 1..ihi + 1],
                );
                for (((o, &c), &l), &r) in out.iter_mut().zip(c).zip(l).zip(r) {
                    *o = 0.5 * c + 0.25 * l + 0.25 * r;
                }
            }
            if dlo == 0 {
                field[0] = (0.5 * next[0] + 0.25 * next[1]) / 0.75;
            }
            if dhi == len {
                field[len - 1] = (0.5 * next[len - 1] + 0.25 * next[len - 2]) / 0.75;
            }
        }
        for (a, &f) in acc[dlo..dhi].iter_mut().zip(&field[dlo..dhi]) {
            *a += f;
        }
        // `next` outside [nlo, nhi) is zero already; clear the span for the next step.
        next[nlo..nhi].fill(0.0);
        (lo, hi) = (dlo, dhi);
        t += 1;
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::corners::synthetic;
    use crate::perception::edges::{Canny, CannyParams, Edgel};
    use crate::perception::flow::{LkParams, NormalFlow, NormalFlowParams, PyramidLk};

    /// The wave–diffusion as first written, one edgel's three components at a time and
    /// straight into `received`, step by step: the definition the kernels must reproduce.
    fn reference_waves(
        decay: f32,
        contour: &Contour,
        fixed: &[(usize, (f32, f32))],
    ) -> (Vec<[f64; 3]>, usize) {
        fn wave(decay: f32, idx: &[usize], (u, v): (f32, f32), received: &mut [[f64; 3]]) -> usize {
            let len = idx.len();
            if len == 0 {
                return 0;
            }
            let (mut field, mut next) = (vec![[0.0f64; 3]; len], vec![[0.0f64; 3]; len]);
            let (u, v) = (u as f64, v as f64);
            let mut emit = Some([0.5, 0.5 * u, 0.5 * v]);
            let decay = decay as f64;
            let (mut lo, mut hi) = (0usize, 0usize);
            let mut peak = 0.5f64;
            let mut t = 0;
            loop {
                let mut alive = false;
                let (mut nlo, mut nhi) = (usize::MAX, 0usize);
                let floor = 1e-9 * peak;
                peak *= decay;
                for j in (lo + 1..(hi + 1).min(len)).rev() {
                    let f = field[j - 1];
                    if f[0] > floor {
                        next[j] = [f[0] * decay, f[1] * decay, f[2] * decay];
                        alive = true;
                        nlo = nlo.min(j);
                        nhi = nhi.max(j + 1);
                    } else {
                        next[j] = [0.0; 3];
                    }
                }
                next[lo] = [0.0; 3];
                if let Some(f) = emit.take() {
                    next[0] = [f[0] * decay, f[1] * decay, f[2] * decay];
                    alive = true;
                    nlo = 0;
                    nhi = nhi.max(1);
                }
                if !alive || t > 4 * len + 64 {
                    break;
                }
                for f in &mut field[lo..hi.min(len)] {
                    *f = [0.0; 3];
                }
                let (dlo, dhi) = (nlo.saturating_sub(1), (nhi + 1).min(len));
                for j in dlo..dhi {
                    let c = next[j];
                    let mut f = [0.5 * c[0], 0.5 * c[1], 0.5 * c[2]];
                    let mut wsum = 0.5;
                    for nb in [j.checked_sub(1), (j + 1 < len).then_some(j + 1)]
                        .into_iter()
                        .flatten()
                    {
                        wsum += 0.25;
                        for q in 0..3 {
                            f[q] += 0.25 * next[nb][q];
                        }
                    }
                    field[j] = [f[0] / wsum, f[1] / wsum, f[2] / wsum];
                }
                for (j, f) in field.iter().enumerate().take(dhi).skip(dlo) {
                    let r = &mut received[idx[j]];
                    for q in 0..3 {
                        r[q] += f[q];
                    }
                }
                for f in &mut next[nlo..nhi] {
                    *f = [0.0; 3];
                }
                (lo, hi) = (dlo, dhi);
                t += 1;
            }
            t
        }
        let n = contour.edgels.len();
        let mut received = vec![[0.0f64; 3]; n];
        let mut corners: Vec<(usize, (f32, f32))> =
            fixed.iter().copied().filter(|&(i, _)| i < n).collect();
        corners.sort_by_key(|c| c.0);
        corners.dedup_by_key(|c| c.0);
        if corners.is_empty() {
            return (received, 0);
        }
        let mut steps = 0;
        let m = corners.len();
        for k in 0..m {
            let (a, fa) = corners[k];
            let (idx, far): (Vec<usize>, Option<(f32, f32)>) = if k + 1 < m {
                ((a + 1..corners[k + 1].0).collect(), Some(corners[k + 1].1))
            } else if contour.closed {
                let b = corners[0].0;
                ((a + 1..n).chain(0..b).collect(), Some(corners[0].1))
            } else {
                ((a + 1..n).collect(), None)
            };
            steps = steps.max(wave(decay, &idx, fa, &mut received));
            if let Some(fb) = far {
                let back: Vec<usize> = idx.iter().rev().copied().collect();
                steps = steps.max(wave(decay, &back, fb, &mut received));
            }
        }
        if !contour.closed {
            let back: Vec<usize> = (0..corners[0].0).rev().collect();
            steps = steps.max(wave(decay, &back, corners[0].1, &mut received));
        }
        (received, steps)
    }

    #[test]
    fn the_waves_by_kernel_are_the_stepped_waves_and_the_same_bits_on_every_path() {
        // Stretches of every kind: one edgel, two, short and very long ones, open and closed
        // contours, one corner and many, corners at the ends, flows of both signs.
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut next = |m: u64| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed % m
        };
        let mut cases = 0;
        let mut worst = 0.0f64;
        for n in [1usize, 2, 3, 5, 17, 64, 300, 1500] {
            for closed in [false, true] {
                for corners in [1usize, 2, 3, 9] {
                    let mut c = circle(n, 40.0);
                    c.closed = closed;
                    let fixed: Vec<(usize, (f32, f32))> = (0..corners)
                        .map(|_| {
                            let i = next(n as u64 + 1) as usize; // n itself is off the contour
                            let f = (
                                next(2001) as f32 / 100.0 - 10.0,
                                next(2001) as f32 / 37.0 - 27.0,
                            );
                            (i, f)
                        })
                        .collect();
                    let want = reference_waves(0.97, &c, &fixed);
                    let mut first: Option<Vec<[f64; 3]>> = None;
                    for path in simd::available_paths() {
                        // Computed on this path's lanes, not taken from the cache.
                        let mut bufs = WaveBufs::default();
                        for len in 1..=n {
                            let k = compute_wave_kernel(0.97, len, &mut bufs, path);
                            let cached = wave_kernel(0.97, len, &mut bufs, path);
                            assert_eq!(k.steps, cached.steps);
                            assert!(
                                k.received
                                    .iter()
                                    .zip(&cached.received)
                                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                                "kernel of length {len} on {path:?}"
                            );
                        }
                        let got = WaveDiffusion { decay: 0.97 }.waves_on(&c, &fixed, path);
                        assert_eq!(got.1, want.1, "steps, n {n} closed {closed} {path:?}");
                        for (i, (g, w)) in got.0.iter().zip(&want.0).enumerate() {
                            // Components 1 and 2 sum strength x flow (|flow| < 30 here).
                            let scale = [w[0], 30.0 * w[0], 30.0 * w[0]];
                            for q in 0..3 {
                                let err = (g[q] - w[q]).abs() / scale[q].max(1e-300);
                                worst = worst.max(err);
                                assert!(
                                    err <= 1e-12,
                                    "edgel {i} component {q}: {} against {}, n {n} closed {closed} corners {fixed:?} {path:?}",
                                    g[q],
                                    w[q]
                                );
                            }
                        }
                        match &first {
                            None => first = Some(got.0),
                            Some(f) => assert!(
                                f.iter()
                                    .flatten()
                                    .zip(got.0.iter().flatten())
                                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                                "{path:?} differs from the first path"
                            ),
                        }
                    }
                    cases += 1;
                }
            }
        }
        assert_eq!(cases, 64);
        // Not exact: the kernel's sums run in another order.
        assert!(
            worst > 0.0 && worst <= 1e-12,
            "worst relative difference {worst:e}"
        );
    }

    /// A contour made directly: `n` edgels on a circle of radius `r`, closed.
    fn circle(n: usize, r: f32) -> Contour {
        let edgels: Vec<Edgel> = (0..n)
            .map(|i| {
                let a = i as f32 * std::f32::consts::TAU / n as f32;
                Edgel {
                    x: 100.0 + r * a.cos(),
                    y: 100.0 + r * a.sin(),
                    nx: a.cos(),
                    ny: a.sin(),
                    strength: 50.0,
                }
            })
            .collect();
        let mut arclength = vec![0.0];
        for w in edgels.windows(2) {
            arclength
                .push(arclength.last().expect("one") + (w[1].x - w[0].x).hypot(w[1].y - w[0].y));
        }
        Contour {
            edgels,
            arclength,
            closed: true,
            ends: [crate::perception::edges::End::Free; 2],
        }
    }

    /// A translating disc: the smoothest flow along its closed contour is the translation
    /// itself, from the normal flow measured on rendered frames.
    #[test]
    fn hildreth_recovers_a_translation_along_a_closed_contour() {
        let (u, v) = (0.4f32, -0.3f32);
        let scene = |dx: f32, dy: f32| {
            synthetic::render(96, 96, move |x, y| {
                if (x - dx - 47.3).hypot(y - dy - 45.8) <= 20.0 {
                    190.0
                } else {
                    60.0
                }
            })
        };
        let (f0, f1) = (scene(0.0, 0.0), scene(u, v));
        let mut canny = Canny::new(CannyParams::default());
        let contours = canny.contours(&f0);
        assert_eq!(contours.len(), 1);
        let normal = NormalFlow::new(NormalFlowParams::default())
            .compute(&f0, &f1, canny.params.sigma, &contours)
            .expect("same size");
        let (mu, iterations) =
            Hildreth::default().propagate(&contours[0], Measured::normal(&normal[0]), &[]);
        let mut errs: Vec<f32> = mu.iter().map(|m| (m.0 - u).hypot(m.1 - v)).collect();
        errs.sort_by(f32::total_cmp);
        let med = errs[errs.len() / 2];
        println!(
            "hildreth on a translating disc: {} edgels, {iterations} sweeps, end-point error median {med:.4} px, worst {:.4} px",
            errs.len(),
            errs.last().expect("errors")
        );
        assert!(med < 0.03, "median {med}");
    }

    /// Gong & Brady's second-order constraint on a translating disc: where the contour bends
    /// it measures the tangential flow, so the full flow follows from the measurements along
    /// the contour alone, in far fewer sweeps than Hildreth's smoothness needs to carry it.
    #[test]
    fn gong_brady_measures_the_tangential_flow_where_the_contour_bends() {
        for (radius, u, v) in [
            (20.0f32, 0.4f32, -0.3f32),
            (12.0, -0.25, 0.6),
            (30.0, 0.7, 0.1),
        ] {
            let scene = |dx: f32, dy: f32| {
                synthetic::render(112, 112, move |x, y| {
                    if (x - dx - 55.3).hypot(y - dy - 53.8) <= radius {
                        190.0
                    } else {
                        60.0
                    }
                })
            };
            let (f0, f1) = (scene(0.0, 0.0), scene(u, v));
            let mut canny = Canny::new(CannyParams::default());
            let contours = canny.contours(&f0);
            assert_eq!(contours.len(), 1);
            let mut nf = NormalFlow::new(NormalFlowParams::default());
            let normal = nf
                .compute(&f0, &f1, canny.params.sigma, &contours)
                .expect("same size");
            // The second-order measurement at its own, coarser scale.
            let gb = GongBrady::default();
            let mut coarse = NormalFlow::new(NormalFlowParams::default());
            let at_scale = coarse
                .compute(&f0, &f1, gb.sigma, &contours)
                .expect("same size");
            let tangential = coarse.tangential(&contours, &at_scale, None);
            let c = &contours[0];
            let mut terr: Vec<f32> = c
                .edgels
                .iter()
                .zip(&tangential[0])
                .filter(|(_, t)| t.value.is_finite())
                .map(|(e, t)| (t.value - (-e.ny * u + e.nx * v)).abs())
                .collect();
            terr.sort_by(f32::total_cmp);
            let tmed = terr[terr.len() / 2];
            let measured = Measured {
                normal: &normal[0],
                tangential: &tangential[0],
            };
            let (mu, sweeps) = gb.propagate(c, measured, &[]);
            let (_, hsweeps) = Hildreth::default().propagate(c, measured, &[]);
            let mut errs: Vec<f32> = mu.iter().map(|m| (m.0 - u).hypot(m.1 - v)).collect();
            errs.sort_by(f32::total_cmp);
            let med = errs[errs.len() / 2];
            println!(
                "gong-brady, disc of radius {radius} moving ({u}, {v}): {} edgels, tangential measurement error median {tmed:.3} px; full flow median {med:.4} px in {sweeps} sweeps (hildreth {hsweeps})",
                c.edgels.len()
            );
            assert!(
                terr.len() * 10 >= c.edgels.len() * 9,
                "{} measured",
                terr.len()
            );
            assert!(tmed < 0.06, "tangential median {tmed}");
            assert!(med < 0.05, "median {med}");
            assert!(sweeps * 3 < hsweeps, "{sweeps} sweeps against {hsweeps}");
        }
    }

    /// The seed's claim about Hildreth's scheme: the sweeps to converge grow with the square of
    /// the contour's length. Circles of 50 to 800 edgels, the normal flow of a translation.
    #[test]
    fn hildreth_sweeps_grow_with_the_square_of_the_length() {
        let (u, v) = (0.5f32, 0.2f32);
        let mut pts = Vec::new();
        for n in [50usize, 100, 200, 400, 800] {
            let c = circle(n, n as f32 / std::f32::consts::TAU);
            let normal: Vec<f32> = c.edgels.iter().map(|e| e.nx * u + e.ny * v).collect();
            // Sweeps until every edgel is within 0.01 px of the true flow: the update-size test
            // of `propagate` stops long contours early, their slow modes change little a sweep.
            let err = |mu: &[(f64, f64)]| {
                mu.iter()
                    .map(|m| (m.0 - u as f64).hypot(m.1 - v as f64))
                    .fold(0.0f64, f64::max)
            };
            let (mu, it) = Hildreth::default().sweep(&c, &normal, &[], |mu, _| err(mu) < 0.01);
            let worst = mu
                .iter()
                .map(|m| (m.0 - u).hypot(m.1 - v))
                .fold(0.0f32, f32::max);
            println!("hildreth, {n} edgels: {it} sweeps, worst error {worst:.4} px");
            pts.push(((n as f64).ln(), (it as f64).ln()));
        }
        // Least-squares slope of log sweeps against log length.
        let k = pts.len() as f64;
        let (sx, sy) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
        let (mx, my) = (sx / k, sy / k);
        let slope = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>()
            / pts.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>();
        println!("hildreth: sweeps grow as length^{slope:.2}");
        assert!(slope > 1.7 && slope < 2.3, "exponent {slope:.2}");
    }

    /// Wave–diffusion on a translating square, its four corners tracked by Lucas–Kanade: the
    /// full flow along the contour between them against the translation; and the steps needed
    /// stay within the arclength between corners.
    #[test]
    fn wave_diffusion_propagates_corner_flow_along_the_contour() {
        let (u, v) = (0.6f32, -0.35f32);
        let scene = |dx: f32, dy: f32| {
            synthetic::render(96, 96, move |x, y| {
                let (s, c) = 0.3f32.sin_cos();
                let (px, py) = (x - dx - 48.2, y - dy - 47.6);
                if (c * px + s * py).abs() <= 22.0 && (-s * px + c * py).abs() <= 22.0 {
                    180.0
                } else {
                    60.0
                }
            })
        };
        let (f0, f1) = (scene(0.0, 0.0), scene(u, v));
        let mut canny = Canny::new(CannyParams::default());
        let contours = canny.contours(&f0);
        let longest = contours
            .iter()
            .max_by_key(|c| c.edgels.len())
            .expect("a contour");
        let normal = NormalFlow::new(NormalFlowParams::default())
            .compute(&f0, &f1, canny.params.sigma, std::slice::from_ref(longest))
            .expect("same size");
        let cs: Vec<(f32, f32)> = crate::perception::corners::by_name("harris", 50)
            .expect("harris")
            .detect(&f0)
            .iter()
            .map(|c| (c.x, c.y))
            .collect();
        let tracked = PyramidLk::new(LkParams::default())
            .track(&f0, &f1, &cs)
            .expect("same size");
        // Each tracked corner onto the nearest edgel within 2 px.
        let mut fixed = Vec::new();
        for (c, t) in cs.iter().zip(&tracked) {
            let Some(t) = t else { continue };
            let (k, d) = longest
                .edgels
                .iter()
                .enumerate()
                .map(|(k, e)| (k, (e.x - c.0).hypot(e.y - c.1)))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .expect("edgels");
            if d < 2.0 {
                fixed.push((k, (t.0 - c.0, t.1 - c.1)));
            }
        }
        assert!(fixed.len() >= 4, "{} corners on the contour", fixed.len());
        let (flow, steps) =
            WaveDiffusion::default().propagate(longest, Measured::normal(&normal[0]), &fixed);
        let mut errs: Vec<f32> = flow.iter().map(|f| (f.0 - u).hypot(f.1 - v)).collect();
        errs.sort_by(f32::total_cmp);
        let med = errs[errs.len() / 2];
        let (hflow, sweeps) =
            Hildreth::default().propagate(longest, Measured::normal(&normal[0]), &fixed);
        let mut herrs: Vec<f32> = hflow.iter().map(|f| (f.0 - u).hypot(f.1 - v)).collect();
        herrs.sort_by(f32::total_cmp);
        println!(
            "square: {} edgels, {} corners; wave-diffusion {steps} steps, median error {med:.4} px; hildreth {sweeps} sweeps, median {:.4} px",
            flow.len(),
            fixed.len(),
            herrs[herrs.len() / 2]
        );
        assert!(med < 0.05, "median {med}");
        // Cost: a straight contour with corners every L edgels; the steps grow linearly with L
        // (the seed's claim), against Hildreth's square.
        let mut pts = Vec::new();
        for l in [25usize, 50, 100, 200, 400] {
            let c = {
                let edgels: Vec<Edgel> = (0..4 * l)
                    .map(|i| Edgel {
                        x: i as f32,
                        y: 10.0,
                        nx: 0.0,
                        ny: 1.0,
                        strength: 50.0,
                    })
                    .collect();
                let arclength = (0..4 * l).map(|i| i as f32).collect();
                Contour {
                    edgels,
                    arclength,
                    closed: false,
                    ends: [crate::perception::edges::End::Free; 2],
                }
            };
            let normal: Vec<f32> = vec![v; 4 * l];
            let fixed: Vec<(usize, (f32, f32))> =
                (0..=4).map(|k| ((k * l).min(4 * l - 1), (u, v))).collect();
            let (flow, steps) =
                WaveDiffusion::default().propagate(&c, Measured::normal(&normal), &fixed);
            let worst = flow
                .iter()
                .map(|f| (f.0 - u).hypot(f.1 - v))
                .fold(0.0f32, f32::max);
            println!(
                "wave-diffusion, corners {l} edgels apart: {steps} steps, worst error {worst:.5} px"
            );
            assert!(worst < 1e-3);
            pts.push(((l as f64).ln(), (steps as f64).ln()));
        }
        // The arclength between corners and the diffusion's tail, which grows as its square
        // root (measured 53, 86, 147, 262, 483 steps for 25 to 400 edgels), where Hildreth's
        // sweeps grow as the square.
        for (l, (_, ls)) in [25usize, 50, 100, 200, 400].iter().zip(&pts) {
            let steps = ls.exp().round() as usize;
            let tail = 5.0 * (*l as f64).sqrt() + 10.0;
            assert!(
                steps as f64 <= *l as f64 + tail,
                "{steps} steps for corners {l} apart"
            );
        }
    }
}
