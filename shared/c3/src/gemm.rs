//! An allocation-free GEMM for the Riccati recursion's sizes (tens to a few hundred):
//! C ← α A B + β C on column-major views.
//!
//! One driver walks C in MR × NR blocks, packing each panel of NR columns of B (depth up to
//! [`PANEL_K`]) into a fixed stack buffer — no heap, unlike `matrixmultiply` (nalgebra's
//! GEMM), which allocates its packing buffers on every call. A micro-kernel chosen once per
//! call from what the CPU has computes one block: AVX-512 16 × 8 (16 zmm accumulators),
//! AVX2 + FMA 8 × 6 (12 ymm accumulators), both reading A in place with masked loads at the
//! bottom edge, or a portable 8 × 4. On this machine's AVX-512 it runs the Riccati shapes
//! 0–15% faster than `matrixmultiply` (`cargo run --release -p knead-c3 --example
//! gemm_speed`), so the recursion uses it always.

use nalgebra::{Dyn, Matrix, RawStorage, RawStorageMut};

/// Depth of one packed panel of B (its NR columns fit a stack buffer).
const PANEL_K: usize = 256;

/// The widest panel any kernel packs.
const MAX_NR: usize = 8;

/// Below this many multiply-adds (m·n·k) a plain column loop beats blocking: the blocked
/// kernels compute whole 16 × 8 blocks, mostly padding on a cart-pole's 4 × 4 products.
const SMALL: usize = 2048;

/// A micro-kernel: which instruction set computes the blocks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    /// 16 × 8 blocks in AVX-512 registers.
    #[cfg(target_arch = "x86_64")]
    Avx512,
    /// 8 × 6 blocks in AVX2 registers with fused multiply-adds.
    #[cfg(target_arch = "x86_64")]
    Avx2,
    /// 8 × 4 blocks in portable code (whatever the compiler vectorises).
    Portable,
}

impl Kernel {
    /// The fastest kernel this CPU runs.
    pub fn detect() -> Kernel {
        #[cfg(target_arch = "x86_64")]
        for kernel in [Kernel::Avx512, Kernel::Avx2] {
            if kernel.runs_here() {
                return kernel;
            }
        }
        Kernel::Portable
    }

    /// Whether this CPU has the kernel's instruction set.
    pub fn runs_here(self) -> bool {
        match self {
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            Kernel::Portable => true,
        }
    }

    /// Every kernel this CPU runs, fastest first (tests check each).
    pub fn available() -> Vec<Kernel> {
        let all = [
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512,
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2,
            Kernel::Portable,
        ];
        all.into_iter().filter(|k| k.runs_here()).collect()
    }
}

/// C ← α A B + β C with the fastest kernel, allocating nothing. Shapes must agree (checked).
pub fn gemm<SC, SA, SB>(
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
    gemm_impl(None, c, alpha, a, b, beta);
}

/// [`gemm`] with a given kernel for the blocked sizes (which the CPU must run: one of
/// [`Kernel::available`]).
pub fn gemm_with<SC, SA, SB>(
    kernel: Kernel,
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
    assert!(
        kernel.runs_here(),
        "gemm: this CPU cannot run the {kernel:?} kernel"
    );
    gemm_impl(Some(kernel), c, alpha, a, b, beta);
}

fn gemm_impl<SC, SA, SB>(
    kernel: Option<Kernel>,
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
    let (m, n) = c.shape();
    let k = a.ncols();
    assert!(
        a.nrows() == m && b.nrows() == k && b.ncols() == n,
        "gemm: C {m}×{n} ← A {}×{} · B {}×{}",
        a.nrows(),
        k,
        b.nrows(),
        b.ncols()
    );
    assert!(c.strides().0 == 1 && a.strides().0 == 1 && b.strides().0 == 1);
    let ops = Operands {
        m,
        n,
        k,
        alpha,
        beta,
        a: a.data.ptr(),
        lda: a.strides().1,
        b: b.data.ptr(),
        ldb: b.strides().1,
        c: c.data.ptr_mut(),
        ldc: c.strides().1,
    };
    // SAFETY: the pointers and strides describe matrices of the asserted shapes, and the
    // kernel's instruction set is present (asserted).
    unsafe {
        if m * n * k < SMALL {
            return small(&ops);
        }
        match kernel.unwrap_or_else(Kernel::detect) {
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => drive::<16, 8>(&ops, block_avx512),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => drive::<8, 6>(&ops, block_avx2),
            Kernel::Portable => drive::<8, 4>(&ops, block_portable),
        }
    }
}

/// The three column-major matrices of one product.
struct Operands {
    m: usize,
    n: usize,
    k: usize,
    alpha: f64,
    beta: f64,
    a: *const f64,
    lda: usize,
    b: *const f64,
    ldb: usize,
    c: *mut f64,
    ldc: usize,
}

/// One block of C: `mr` ≤ MR rows from `c` (stride `ldc`), `nr` ≤ NR columns, from `kc`
/// steps of A (from `a`, stride `lda`) and the packed panel (NR values per step, zero past
/// `nr`). `first`: the block's first panel, where β applies.
struct Block {
    kc: usize,
    a: *const f64,
    lda: usize,
    panel: *const f64,
    mr: usize,
    nr: usize,
    alpha: f64,
    beta: f64,
    first: bool,
    c: *mut f64,
    ldc: usize,
}

type BlockKernel = unsafe fn(&Block);

/// Walks C in MR × NR blocks, packing B's panels.
///
/// # Safety
/// `ops` must describe valid matrices; `kernel` must run on this CPU and handle MR × NR.
unsafe fn drive<const MR: usize, const NR: usize>(ops: &Operands, kernel: BlockKernel) {
    debug_assert!(NR <= MAX_NR);
    // SAFETY (whole body): indices stay below (m, k) for A, (k, n) for B, (m, n) for C.
    unsafe {
        if ops.k == 0 {
            for j in 0..ops.n {
                for i in 0..ops.m {
                    let dst = ops.c.add(i + j * ops.ldc);
                    *dst = if ops.beta == 0.0 {
                        0.0
                    } else {
                        ops.beta * *dst
                    };
                }
            }
            return;
        }
        // Written before it is read (kc · NR entries per panel); not zeroed, which would cost
        // a 16 KiB memset per product.
        let mut panel = [std::mem::MaybeUninit::<f64>::uninit(); MAX_NR * PANEL_K];
        let mut j0 = 0;
        while j0 < ops.n {
            let nr = NR.min(ops.n - j0);
            let mut k0 = 0;
            while k0 < ops.k {
                let kc = PANEL_K.min(ops.k - k0);
                for kk in 0..kc {
                    for jj in 0..NR {
                        panel[kk * NR + jj].write(if jj < nr {
                            *ops.b.add(k0 + kk + (j0 + jj) * ops.ldb)
                        } else {
                            0.0
                        });
                    }
                }
                let mut i0 = 0;
                while i0 < ops.m {
                    kernel(&Block {
                        kc,
                        a: ops.a.add(i0 + k0 * ops.lda),
                        lda: ops.lda,
                        panel: panel.as_ptr().cast::<f64>(),
                        mr: MR.min(ops.m - i0),
                        nr,
                        alpha: ops.alpha,
                        beta: ops.beta,
                        first: k0 == 0,
                        c: ops.c.add(i0 + j0 * ops.ldc),
                        ldc: ops.ldc,
                    });
                    i0 += MR;
                }
                k0 += kc;
            }
            j0 += NR;
        }
    }
}

/// Small products: four rows of one column of C at a time, accumulated in registers.
///
/// # Safety
/// `ops` must describe valid matrices.
unsafe fn small(ops: &Operands) {
    const R: usize = 4;
    // SAFETY (whole body): indices stay below (m, k) for A, (k, n) for B, (m, n) for C.
    unsafe {
        for j in 0..ops.n {
            let bj = ops.b.add(j * ops.ldb);
            let cj = ops.c.add(j * ops.ldc);
            let mut i0 = 0;
            while i0 < ops.m {
                let rows = R.min(ops.m - i0);
                let mut acc = [0.0f64; R];
                for kk in 0..ops.k {
                    let f = *bj.add(kk);
                    let a = ops.a.add(i0 + kk * ops.lda);
                    for (t, v) in acc.iter_mut().enumerate() {
                        if t < rows {
                            *v += *a.add(t) * f;
                        }
                    }
                }
                for (t, v) in acc.iter().enumerate().take(rows) {
                    let dst = cj.add(i0 + t);
                    *dst = if ops.beta == 0.0 {
                        ops.alpha * v
                    } else {
                        ops.alpha * v + ops.beta * *dst
                    };
                }
                i0 += R;
            }
        }
    }
}

/// 16 × 8 in AVX-512: two vectors of A times eight broadcasts of B per step.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn block_avx512(blk: &Block) {
    use std::arch::x86_64::*;
    const NR: usize = 8;
    let lanes = |count: usize| -> __mmask8 { ((1u32 << count.min(8)) - 1) as __mmask8 };
    let (lo, hi) = (lanes(blk.mr), lanes(blk.mr.saturating_sub(8)));
    // SAFETY (whole body): masked loads and stores touch only rows below mr; pointers past
    // an edge are formed with wrapping arithmetic and only used under an empty mask.
    unsafe {
        let mut acc = [_mm512_setzero_pd(); 2 * NR];
        let (mut a, mut bp) = (blk.a, blk.panel);
        for _ in 0..blk.kc {
            let a0 = _mm512_maskz_loadu_pd(lo, a);
            let a1 = _mm512_maskz_loadu_pd(hi, a.wrapping_add(8));
            for jj in 0..NR {
                let b = _mm512_set1_pd(*bp.add(jj));
                acc[2 * jj] = _mm512_fmadd_pd(a0, b, acc[2 * jj]);
                acc[2 * jj + 1] = _mm512_fmadd_pd(a1, b, acc[2 * jj + 1]);
            }
            a = a.wrapping_add(blk.lda);
            bp = bp.add(NR);
        }
        let (va, vb) = (_mm512_set1_pd(blk.alpha), _mm512_set1_pd(blk.beta));
        for jj in 0..blk.nr {
            for (h, mask) in [(0, lo), (1, hi)] {
                if mask == 0 {
                    continue;
                }
                let dst = blk.c.wrapping_add(jj * blk.ldc + 8 * h);
                let v = acc[2 * jj + h];
                let out = if blk.first && blk.beta == 0.0 {
                    _mm512_mul_pd(va, v)
                } else if blk.first {
                    let old = _mm512_maskz_loadu_pd(mask, dst);
                    _mm512_fmadd_pd(va, v, _mm512_mul_pd(vb, old))
                } else {
                    _mm512_fmadd_pd(va, v, _mm512_maskz_loadu_pd(mask, dst))
                };
                _mm512_mask_storeu_pd(dst, mask, out);
            }
        }
    }
}

/// 8 × 6 in AVX2 + FMA: two vectors of A times six broadcasts of B per step.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn block_avx2(blk: &Block) {
    use std::arch::x86_64::*;
    const NR: usize = 6;
    let lanes = |count: usize| -> __m256i {
        let c = count.min(4) as i64;
        _mm256_set_epi64x(
            if c > 3 { -1 } else { 0 },
            if c > 2 { -1 } else { 0 },
            if c > 1 { -1 } else { 0 },
            if c > 0 { -1 } else { 0 },
        )
    };
    let (lo, hi) = (lanes(blk.mr), lanes(blk.mr.saturating_sub(4)));
    let hi_empty = blk.mr <= 4;
    // SAFETY (whole body): as for the AVX-512 block: masked accesses cover rows below mr.
    unsafe {
        let mut acc = [_mm256_setzero_pd(); 2 * NR];
        let (mut a, mut bp) = (blk.a, blk.panel);
        for _ in 0..blk.kc {
            let a0 = _mm256_maskload_pd(a, lo);
            let a1 = _mm256_maskload_pd(a.wrapping_add(4), hi);
            for jj in 0..NR {
                let b = _mm256_broadcast_sd(&*bp.add(jj));
                acc[2 * jj] = _mm256_fmadd_pd(a0, b, acc[2 * jj]);
                acc[2 * jj + 1] = _mm256_fmadd_pd(a1, b, acc[2 * jj + 1]);
            }
            a = a.wrapping_add(blk.lda);
            bp = bp.add(NR);
        }
        let (va, vb) = (_mm256_set1_pd(blk.alpha), _mm256_set1_pd(blk.beta));
        for jj in 0..blk.nr {
            for (h, mask) in [(0, lo), (1, hi)] {
                if h == 1 && hi_empty {
                    continue;
                }
                let dst = blk.c.wrapping_add(jj * blk.ldc + 4 * h);
                let v = acc[2 * jj + h];
                let out = if blk.first && blk.beta == 0.0 {
                    _mm256_mul_pd(va, v)
                } else if blk.first {
                    let old = _mm256_maskload_pd(dst, mask);
                    _mm256_fmadd_pd(va, v, _mm256_mul_pd(vb, old))
                } else {
                    _mm256_fmadd_pd(va, v, _mm256_maskload_pd(dst, mask))
                };
                _mm256_maskstore_pd(dst, mask, out);
            }
        }
    }
}

/// 8 × 4 in portable code.
unsafe fn block_portable(blk: &Block) {
    const MR: usize = 8;
    const NR: usize = 4;
    // SAFETY (whole body): reads stay below mr rows of A and kc steps of the panel; writes
    // stay in the mr × nr block of C.
    unsafe {
        let mut acc = [[0.0f64; MR]; NR];
        for kk in 0..blk.kc {
            let a = blk.a.add(kk * blk.lda);
            // Full blocks load unconditionally (so the compiler vectorises the loop).
            let av: [f64; MR] = if blk.mr == MR {
                std::array::from_fn(|i| *a.add(i))
            } else {
                std::array::from_fn(|i| if i < blk.mr { *a.add(i) } else { 0.0 })
            };
            let bv = std::slice::from_raw_parts(blk.panel.add(kk * NR), NR);
            for (col, &b) in acc.iter_mut().zip(bv) {
                for i in 0..MR {
                    col[i] += av[i] * b;
                }
            }
        }
        for (jj, col) in acc.iter().enumerate().take(blk.nr) {
            let cc = blk.c.add(jj * blk.ldc);
            for (i, v) in col.iter().enumerate().take(blk.mr) {
                let dst = cc.add(i);
                *dst = if blk.first && blk.beta == 0.0 {
                    blk.alpha * v
                } else if blk.first {
                    blk.alpha * v + blk.beta * *dst
                } else {
                    blk.alpha * v + *dst
                };
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    #[test]
    fn every_kernel_matches_nalgebra_on_odd_shapes_and_views() {
        let mut seed = 3u64;
        let mut r = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for kernel in Kernel::available() {
            for (m, n, k) in [
                (1, 1, 1),
                (7, 5, 3),
                (8, 4, 9),
                (4, 6, 2),
                (16, 8, 5),
                (17, 9, 4),
                (55, 75, 54),
                (17, 33, 0),
                (90, 3, 88),
                (20, 13, 300),
            ] {
                let a = DMatrix::from_fn(m + 2, k + 1, |_, _| r());
                let b = DMatrix::from_fn(k + 3, n, |_, _| r());
                let c0 = DMatrix::from_fn(m + 1, n + 2, |_, _| r());
                let av = a.view((1, 1), (m, k));
                let bv = b.view((2, 0), (k, n));
                for beta in [0.0, 1.0, -0.5] {
                    let mut want = c0.clone();
                    want.view_mut((1, 2), (m, n)).gemm(1.5, &av, &bv, beta);
                    let mut got = c0.clone();
                    gemm_with(
                        kernel,
                        &mut got.view_mut((1, 2), (m, n)),
                        1.5,
                        &av,
                        &bv,
                        beta,
                    );
                    assert!(
                        (&want - &got).amax() < 1e-12,
                        "{kernel:?} {m}×{n}×{k}, β {beta}"
                    );
                }
            }
        }
    }
}
