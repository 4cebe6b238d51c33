//! The dense kernels of the Riccati recursion — C ← α A B + β C, the Cholesky factor of the
//! stage's input block and the solve Z ← Z (L Lᵀ)⁻¹ — on one of two back ends, chosen per
//! workspace so both can be timed in the same run and checked against each other:
//!
//! - **knead's own**: [`crate::gemm`]'s micro-kernels; a left-looking Cholesky and a blocked
//!   right-hand triangular solve whose bulk is that GEMM, compiled for the kernel's ISA. The
//!   kernel is the fastest the CPU has, or a given one ([`Linalg::KneadWith`]), so the AVX2
//!   path can be timed on an AVX-512 machine.
//! - **faer 0.24**: `matmul`, LLᵀ in place (scratch from a [`MemBuffer`] sized once, never
//!   per solve), lower and upper triangular solves in place. Products above 4096
//!   multiply-adds (also the block updates inside its LLᵀ and solves) go to private-gemm-x86,
//!   which picks AVX-512 or AVX2 at run time and keeps a thread-local packing buffer (≈ 2 × L3)
//!   that it allocates on a thread's first such product — not caller memory, and the one
//!   allocation faer makes here; smaller products (nano-gemm) and the unblocked parts run on
//!   pulp, whose AVX-512 paths need faer's `nightly` feature, so on stable Rust they stop at
//!   AVX2 + FMA. faer's API cannot hold it to AVX2.
//!
//! Neither allocates per call (`tests/riccati_no_alloc.rs` counts, on both).

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{
    LltRegularization, cholesky_in_place as faer_llt, cholesky_in_place_scratch,
};
use faer::linalg::matmul::matmul;
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};
use faer::{Accum, MatMut, MatRef, Par};
use nalgebra::{DMatrix, Dyn, Matrix, RawStorage, RawStorageMut};

use crate::gemm::{Kernel, gemm_with};

/// Which dense kernels a [`crate::riccati::RiccatiWorkspace`] runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Linalg {
    /// The faster where it was measured (the default; `knead bench c3`, README "C3+"):
    /// knead's own kernel where the CPU has AVX-512 (faer took 1.03–1.46× its time in 11 of
    /// 12 cases there) or AVX2 + FMA (not yet measured against faer on an AVX2-only CPU:
    /// faer's products cannot be held to AVX2 on an AVX-512 one); faer where knead has only
    /// its portable kernel (faer took 0.20–0.37× its time — faer on this AVX-512 machine's
    /// vector units, so only an indication for a machine without them).
    #[default]
    Auto,
    /// knead's own, on the fastest kernel this CPU has (the path before faer).
    Knead,
    /// knead's own on this kernel (one of [`Kernel::available`]).
    KneadWith(Kernel),
    /// faer 0.24 (AVX-512 or AVX2 products, AVX2 + FMA factorisations on stable Rust).
    Faer,
}

impl Linalg {
    /// Every back end this CPU runs: knead's own on each of its kernels, then faer.
    pub fn available() -> Vec<Linalg> {
        let mut v: Vec<Linalg> = Kernel::available()
            .into_iter()
            .map(Linalg::KneadWith)
            .collect();
        v.push(Linalg::Faer);
        v
    }

    /// Whether this CPU runs it.
    pub fn runs_here(self) -> bool {
        match self {
            Linalg::KneadWith(k) => k.runs_here(),
            Linalg::Auto | Linalg::Knead | Linalg::Faer => true,
        }
    }

    /// What it runs on this CPU: `Auto` resolved, `Knead` as its kernel.
    pub fn resolved(self) -> Linalg {
        match self {
            Linalg::Auto => match Kernel::detect() {
                Kernel::Portable => Linalg::Faer,
                simd => Linalg::KneadWith(simd),
            },
            Linalg::Knead => Linalg::KneadWith(Kernel::detect()),
            other => other,
        }
    }

    /// A short name for reports: `knead_avx512`, `knead_avx2`, `knead_portable`, `faer`.
    pub fn name(self) -> String {
        match self.resolved() {
            Linalg::KneadWith(k) => format!("knead_{}", kernel_name(k)),
            _ => "faer".to_string(),
        }
    }

    /// The knead kernel it runs, checked against this CPU (the kernels' target-feature
    /// code must never run on a CPU without the feature).
    fn kernel(self) -> Kernel {
        let k = match self.resolved() {
            Linalg::KneadWith(k) => k,
            _ => Kernel::detect(),
        };
        assert!(k.runs_here(), "this CPU cannot run knead's {k:?} kernel");
        k
    }
}

fn kernel_name(k: Kernel) -> &'static str {
    match k {
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx512 => "avx512",
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx2 => "avx2",
        Kernel::Portable => "portable",
    }
}

/// Scratch memory of the faer Cholesky for blocks up to `dim` square, allocated once.
pub struct DenseScratch {
    dim: usize,
    faer: MemBuffer,
}

impl DenseScratch {
    /// Scratch for factorising `dim`-square blocks.
    pub fn new(dim: usize) -> Self {
        DenseScratch {
            dim,
            faer: MemBuffer::new(cholesky_in_place_scratch::<f64>(
                dim,
                Par::Seq,
                Default::default(),
            )),
        }
    }
}

impl Clone for DenseScratch {
    fn clone(&self) -> Self {
        // Scratch carries no state between calls: a fresh buffer of the same size is a copy.
        DenseScratch::new(self.dim)
    }
}

impl std::fmt::Debug for DenseScratch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DenseScratch")
            .field("dim", &self.dim)
            .finish()
    }
}

/// A faer view of a column-major nalgebra matrix (or view).
fn faer_ref<S: RawStorage<f64, Dyn, Dyn>>(a: &Matrix<f64, Dyn, Dyn, S>) -> MatRef<'_, f64> {
    let (rs, cs) = a.strides();
    // SAFETY: nalgebra's storage holds nrows × ncols elements at these strides, alive and
    // unaliased by writers for the borrow of `a`.
    unsafe { MatRef::from_raw_parts(a.as_ptr(), a.nrows(), a.ncols(), rs as isize, cs as isize) }
}

/// A mutable faer view of a column-major nalgebra matrix (or view).
fn faer_mut<S: RawStorageMut<f64, Dyn, Dyn>>(a: &mut Matrix<f64, Dyn, Dyn, S>) -> MatMut<'_, f64> {
    let (rs, cs) = a.strides();
    let (r, c) = a.shape();
    // SAFETY: as in `faer_ref`, with the exclusive borrow of `a`.
    unsafe { MatMut::from_raw_parts_mut(a.as_mut_ptr(), r, c, rs as isize, cs as isize) }
}

/// C ← α A B + β C (β ∈ {0, 1} in the recursion; any β works).
pub fn mm<SC, SA, SB>(
    linalg: Linalg,
    c: &mut Matrix<f64, Dyn, Dyn, SC>,
    alpha: f64,
    a: &Matrix<f64, Dyn, Dyn, SA>,
    b: &Matrix<f64, Dyn, Dyn, SB>,
    beta: f64,
) where
    SC: RawStorageMut<f64, Dyn, Dyn>,
    SA: RawStorage<f64, Dyn, Dyn>,
    SB: RawStorage<f64, Dyn, Dyn>,
{
    match linalg.resolved() {
        Linalg::Faer => {
            assert!(
                a.nrows() == c.nrows() && b.ncols() == c.ncols() && a.ncols() == b.nrows(),
                "mm: C {}×{} ← A {}×{} · B {}×{}",
                c.nrows(),
                c.ncols(),
                a.nrows(),
                a.ncols(),
                b.nrows(),
                b.ncols()
            );
            let accum = if beta == 0.0 {
                Accum::Replace
            } else {
                if beta != 1.0 {
                    c.apply(|x| *x *= beta);
                }
                Accum::Add
            };
            matmul(
                faer_mut(c),
                accum,
                faer_ref(a),
                faer_ref(b),
                alpha,
                Par::Seq,
            );
        }
        _ => gemm_with(linalg.kernel(), c, alpha, a, b, beta),
    }
}

/// The lower Cholesky factor of the symmetric `a` in place (its strict upper triangle left as
/// it was by knead's kernel, unspecified by faer's). False when `a` is not (numerically)
/// positive definite.
pub fn cholesky(linalg: Linalg, a: &mut DMatrix<f64>, scratch: &mut DenseScratch) -> bool {
    match linalg.resolved() {
        Linalg::Faer => faer_llt(
            faer_mut(a),
            LltRegularization::default(),
            Par::Seq,
            MemStack::new(&mut scratch.faer),
            Default::default(),
        )
        .is_ok(),
        _ => cholesky_knead(linalg.kernel(), a),
    }
}

/// Overwrites Z (r × nv) with Z (L Lᵀ)⁻¹: L the lower triangle of `l`; `ut` = Lᵀ (knead's
/// kernel reads it for its GEMM block updates; faer reads only `l`).
pub fn solve_right(linalg: Linalg, l: &DMatrix<f64>, ut: &DMatrix<f64>, z: &mut DMatrix<f64>) {
    match linalg.resolved() {
        Linalg::Faer => {
            // X = Z (L Lᵀ)⁻¹ ⇔ Xᵀ = L⁻ᵀ (L⁻¹ Zᵀ): two solves on Zᵀ, in place.
            let l = faer_ref(l);
            let mut zt = faer_mut(z).transpose_mut();
            solve_lower_triangular_in_place(l, zt.as_mut(), Par::Seq);
            solve_upper_triangular_in_place(l.transpose(), zt.as_mut(), Par::Seq);
        }
        _ => solve_right_knead(linalg.kernel(), l, ut, z),
    }
}

/// knead's Cholesky (left-looking, column updates on contiguous columns; axpys compiled for
/// the kernel's vector unit).
fn cholesky_knead(kernel: Kernel, a: &mut DMatrix<f64>) -> bool {
    match kernel {
        // SAFETY: the caller's kernel is one this CPU runs (Linalg::runs_here, Kernel::detect).
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx512 => unsafe { cholesky_avx512(a) },
        // SAFETY: as above.
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx2 => unsafe { cholesky_avx2(a) },
        Kernel::Portable => cholesky_body(a),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn cholesky_avx512(a: &mut DMatrix<f64>) -> bool {
    cholesky_body(a)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn cholesky_avx2(a: &mut DMatrix<f64>) -> bool {
    cholesky_body(a)
}

#[inline(always)]
fn cholesky_body(a: &mut DMatrix<f64>) -> bool {
    let n = a.nrows();
    let data = a.as_mut_slice();
    for j in 0..n {
        let (done, rest) = data.split_at_mut(j * n);
        let col = &mut rest[..n];
        for k in 0..j {
            let ljk = done[k * n + j];
            if ljk != 0.0 {
                for (c, x) in col[j..].iter_mut().zip(&done[k * n + j..(k + 1) * n]) {
                    *c -= ljk * x;
                }
            }
        }
        let d = col[j];
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let s = d.sqrt();
        col[j] = s;
        let inv = 1.0 / s;
        for c in &mut col[j + 1..] {
            *c *= inv;
        }
    }
    true
}

/// knead's right-hand solve: blocked, a block of columns updated by all finished columns in
/// one GEMM; only the triangle inside a block substituted column by column.
fn solve_right_knead(kernel: Kernel, l: &DMatrix<f64>, ut: &DMatrix<f64>, z: &mut DMatrix<f64>) {
    match kernel {
        // SAFETY: as in `cholesky_knead`.
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx512 => unsafe { solve_right_avx512(l, ut, z) },
        // SAFETY: as above.
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx2 => unsafe { solve_right_avx2(l, ut, z) },
        Kernel::Portable => solve_right_body(kernel, l, ut, z),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn solve_right_avx512(l: &DMatrix<f64>, ut: &DMatrix<f64>, z: &mut DMatrix<f64>) {
    solve_right_body(Kernel::Avx512, l, ut, z)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn solve_right_avx2(l: &DMatrix<f64>, ut: &DMatrix<f64>, z: &mut DMatrix<f64>) {
    solve_right_body(Kernel::Avx2, l, ut, z)
}

#[inline(always)]
fn solve_right_body(kernel: Kernel, l: &DMatrix<f64>, ut: &DMatrix<f64>, z: &mut DMatrix<f64>) {
    const BLOCK: usize = 16;
    let nv = l.nrows();
    let r = z.nrows();
    // W Lᵀ = Z: W[:, i] = (Z[:, i] − Σ_{j<i} L[i, j] W[:, j]) / L[i, i].
    let mut i0 = 0;
    while i0 < nv {
        let i1 = (i0 + BLOCK).min(nv);
        if i0 > 0 {
            let (done, mut blk) = z.columns_range_pair_mut(0..i0, i0..i1);
            gemm_with(
                kernel,
                &mut blk,
                -1.0,
                &done,
                &ut.view((0, i0), (i0, i1 - i0)),
                1.0,
            );
        }
        let data = z.as_mut_slice();
        for i in i0..i1 {
            let (head, rest) = data.split_at_mut(i * r);
            let col = &mut rest[..r];
            for j in i0..i {
                let lij = l[(i, j)];
                for (c, w) in col.iter_mut().zip(&head[j * r..(j + 1) * r]) {
                    *c -= lij * w;
                }
            }
            let d = 1.0 / l[(i, i)];
            col.iter_mut().for_each(|c| *c *= d);
        }
        i0 = i1;
    }
    // X L = W: X[:, i] = (W[:, i] − Σ_{j>i} L[j, i] X[:, j]) / L[i, i].
    let mut i1 = nv;
    while i1 > 0 {
        let i0 = i1.saturating_sub(BLOCK);
        if i1 < nv {
            let (mut blk, later) = z.columns_range_pair_mut(i0..i1, i1..nv);
            gemm_with(
                kernel,
                &mut blk,
                -1.0,
                &later,
                &l.view((i1, i0), (nv - i1, i1 - i0)),
                1.0,
            );
        }
        let data = z.as_mut_slice();
        for i in (i0..i1).rev() {
            let (head, later) = data.split_at_mut((i + 1) * r);
            let col = &mut head[i * r..];
            for j in i + 1..i1 {
                let lji = l[(j, i)];
                let k = j - i - 1;
                for (c, x) in col.iter_mut().zip(&later[k * r..(k + 1) * r]) {
                    *c -= lji * x;
                }
            }
            let d = 1.0 / l[(i, i)];
            col.iter_mut().for_each(|c| *c *= d);
        }
        i1 = i0;
    }
}
