//! Lemke's vector kernels (AVX-512, AVX2, portable: each this CPU runs) give the same bits:
//! they multiply and subtract separately, with no fused multiply-add, so a kernel chosen to
//! time another ISA changes the speed and nothing else. A kernel the CPU lacks is refused by
//! the settings, not run.

use knead_lcp::generate::{Rng, murty, random_p_matrix, stewart_trinkle};
use knead_lcp::lemke::AxpyKernel;
use knead_lcp::{Lcp, LcpSettings, LcpSolver};

#[test]
fn every_kernel_gives_the_same_solution_bit_for_bit() {
    let mut rng = Rng::new(11);
    let problems: Vec<Lcp> = vec![
        stewart_trinkle(17, 4, 24, &mut rng),
        stewart_trinkle(50, 4, 96, &mut rng),
        murty(10),
        random_p_matrix(60, &mut rng),
    ];
    let kernels = AxpyKernel::available();
    assert!(kernels.contains(&AxpyKernel::Portable));
    for lcp in &problems {
        let mut solutions = Vec::new();
        for &k in &kernels {
            let settings = LcpSettings {
                max_pivots: Some(1 << 12),
                kernel: Some(k),
                ..LcpSettings::default()
            };
            let mut solver = LcpSolver::new(lcp.n, settings).unwrap();
            let report = solver.solve(lcp).unwrap();
            solutions.push((k, report.pivots, solver.z().to_vec()));
        }
        let (k0, p0, z0) = &solutions[0];
        for (k, p, z) in &solutions[1..] {
            assert_eq!(p, p0, "n {}: pivots {k:?} against {k0:?}", lcp.n);
            assert!(
                z.iter().zip(z0).all(|(a, b)| a.to_bits() == b.to_bits()),
                "n {}: {k:?} and {k0:?} differ",
                lcp.n
            );
        }
    }
}

#[test]
fn a_kernel_the_cpu_lacks_is_refused() {
    #[cfg(target_arch = "x86_64")]
    for k in [AxpyKernel::Avx512, AxpyKernel::Avx2] {
        let settings = LcpSettings {
            kernel: Some(k),
            ..LcpSettings::default()
        };
        match LcpSolver::new(8, settings) {
            Ok(_) => assert!(k.runs_here()),
            Err(e) => {
                assert!(!k.runs_here());
                assert!(e.to_string().contains("lacks"), "{e}");
            }
        }
    }
}
