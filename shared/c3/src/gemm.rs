//! An allocation-free GEMM for the Riccati recursion's sizes (tens to a few hundred):
//! C ← α A B + β C on column-major views, a register-blocked micro-kernel (16 × 4 for
//! AVX-512, 8 × 4 otherwise) over panels of B packed into a fixed stack buffer (no heap), compiled for
//! AVX-512, for AVX2 + FMA and for the baseline target, the first the CPU has chosen at run
//! time. `matrixmultiply` (nalgebra's GEMM)
//! is about twice as fast here but allocates its packing buffers on every call, which the
//! allocation-free mode of the Riccati workspace must not.

use nalgebra::{Dyn, Matrix, RawStorage, RawStorageMut};

/// C ← α A B + β C by [`gemm`] when `allocation_free`, else by nalgebra's (matrixmultiply:
/// about twice as fast on this machine's AVX-512, but it allocates its packing buffers).
pub fn mul<SC, SA, SB>(
    allocation_free: bool,
    c: &mut Matrix<f64, Dyn, Dyn, SC>,
    alpha: f64,
    a: &Matrix<f64, Dyn, Dyn, SA>,
    b: &Matrix<f64, Dyn, Dyn, SB>,
    beta: f64,
) where
    SC: RawStorageMut<f64, Dyn, Dyn> + nalgebra::StorageMut<f64, Dyn, Dyn>,
    SA: RawStorage<f64, Dyn, Dyn> + nalgebra::Storage<f64, Dyn, Dyn>,
    SB: RawStorage<f64, Dyn, Dyn> + nalgebra::Storage<f64, Dyn, Dyn>,
{
    if allocation_free {
        gemm(c, alpha, a, b, beta);
    } else {
        c.gemm(alpha, a, b, beta);
    }
}

/// C ← α A B + β C, allocating nothing. Shapes must agree (checked).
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
    let (ldc, lda, ldb) = (c.strides().1, a.strides().1, b.strides().1);
    let (pc, pa, pb) = (c.data.ptr_mut(), a.data.ptr(), b.data.ptr());
    // SAFETY: the pointers and strides describe matrices of the asserted shapes; every
    // access below stays within rows 0..m/k and columns 0..n/k of them.
    unsafe {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                return gemm_avx512(m, n, k, alpha, pa, lda, pb, ldb, beta, pc, ldc);
            }
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                return gemm_avx2(m, n, k, alpha, pa, lda, pb, ldb, beta, pc, ldc);
            }
        }
        gemm_kernel::<false, 8, 4>(m, n, k, alpha, pa, lda, pb, ldb, beta, pc, ldc);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn gemm_avx512(
    m: usize,
    n: usize,
    k: usize,
    alpha: f64,
    pa: *const f64,
    lda: usize,
    pb: *const f64,
    ldb: usize,
    beta: f64,
    pc: *mut f64,
    ldc: usize,
) {
    // SAFETY: as for `gemm_kernel`; this copy is compiled for AVX-512, present here.
    unsafe { gemm_kernel::<true, 16, 4>(m, n, k, alpha, pa, lda, pb, ldb, beta, pc, ldc) }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn gemm_avx2(
    m: usize,
    n: usize,
    k: usize,
    alpha: f64,
    pa: *const f64,
    lda: usize,
    pb: *const f64,
    ldb: usize,
    beta: f64,
    pc: *mut f64,
    ldc: usize,
) {
    // SAFETY: as for `gemm_kernel`; this copy is compiled for AVX2 + FMA, present here.
    unsafe { gemm_kernel::<true, 8, 4>(m, n, k, alpha, pa, lda, pb, ldb, beta, pc, ldc) }
}

/// a·b + c: fused where the CPU fuses (the AVX2 + FMA copy), else a multiply and an add
/// (a software `fma` call would be far slower).
#[inline(always)]
fn madd<const FMA: bool>(a: f64, b: f64, c: f64) -> f64 {
    if FMA { a.mul_add(b, c) } else { a * b + c }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn gemm_kernel<const FMA: bool, const MR: usize, const NR: usize>(
    m: usize,
    n: usize,
    k: usize,
    alpha: f64,
    pa: *const f64,
    lda: usize,
    pb: *const f64,
    ldb: usize,
    beta: f64,
    pc: *mut f64,
    ldc: usize,
) {
    // SAFETY (whole body): indices stay below (m, k) for A, (k, n) for B, (m, n) for C;
    // partial blocks read zeros in place of the rows and columns past the edge.
    unsafe {
        let mut j0 = 0;
        // B's panel of NR columns, packed kk-major so the inner loop reads it in order.
        let mut panel = [0.0f64; 8 * PANEL_K];
        debug_assert!(NR <= 8);
        while j0 < n {
            let nr = NR.min(n - j0);
            let mut k0 = 0;
            while k0 < k || (k == 0 && k0 == 0) {
                let kc = PANEL_K.min(k - k0);
                for kk in 0..kc {
                    for jj in 0..NR {
                        panel[kk * NR + jj] = if jj < nr {
                            *pb.add(k0 + kk + (j0 + jj) * ldb)
                        } else {
                            0.0
                        };
                    }
                }
                let first = k0 == 0;
                let mut i0 = 0;
                while i0 < m {
                    let mr = MR.min(m - i0);
                    let mut acc = [[0.0f64; MR]; NR];
                    for kk in 0..kc {
                        let a = pa.add(i0 + (k0 + kk) * lda);
                        let av: [f64; MR] = if mr == MR {
                            std::array::from_fn(|i| *a.add(i))
                        } else {
                            std::array::from_fn(|i| if i < mr { *a.add(i) } else { 0.0 })
                        };
                        let bv = &panel[kk * NR..kk * NR + NR];
                        for (jj, col) in acc.iter_mut().enumerate() {
                            let b = bv[jj];
                            for i in 0..MR {
                                col[i] = madd::<FMA>(av[i], b, col[i]);
                            }
                        }
                    }
                    for (jj, col) in acc.iter().enumerate().take(nr) {
                        let cc = pc.add(i0 + (j0 + jj) * ldc);
                        for (i, v) in col.iter().enumerate().take(mr) {
                            let dst = cc.add(i);
                            *dst = if first && beta == 0.0 {
                                alpha * v
                            } else if first {
                                alpha * v + beta * *dst
                            } else {
                                alpha * v + *dst
                            };
                        }
                    }
                    i0 += MR;
                }
                if k == 0 {
                    break;
                }
                k0 += kc;
            }
            j0 += NR;
        }
    }
}

/// Depth of one packed panel of B (its NR columns fit a stack buffer).
const PANEL_K: usize = 256;

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    #[test]
    fn matches_nalgebra_on_odd_shapes_and_views() {
        let mut seed = 3u64;
        let mut r = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for (m, n, k) in [
            (1, 1, 1),
            (7, 5, 3),
            (8, 4, 9),
            (55, 75, 54),
            (17, 33, 0),
            (90, 3, 88),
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
                gemm(&mut got.view_mut((1, 2), (m, n)), 1.5, &av, &bv, beta);
                assert!((&want - &got).amax() < 1e-12, "{m}×{n}×{k}, β {beta}");
            }
        }
    }
}
