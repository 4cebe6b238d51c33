//! Dense LU with partial pivoting, in place on caller-provided buffers: used to solve a
//! complementary basis exactly (the "polish" that turns a Lemke basis into an accurate
//! solution). Sizes here are a few hundred at most; nothing allocates.

/// The matrix is singular to working precision.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Singular;

/// Factors the k × k row-major `a` in place (L unit-lower below the diagonal, U on and above)
/// with row pivots in `piv`. A pivot below `k · ε · max|a|` counts as singular.
pub fn factor(a: &mut [f64], k: usize, piv: &mut [usize]) -> Result<(), Singular> {
    let scale = a[..k * k].iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let tol = k as f64 * f64::EPSILON * scale.max(f64::MIN_POSITIVE);
    for col in 0..k {
        let (mut best, mut best_row) = (0.0, col);
        for row in col..k {
            let v = a[row * k + col].abs();
            if v > best {
                best = v;
                best_row = row;
            }
        }
        if best <= tol {
            return Err(Singular);
        }
        piv[col] = best_row;
        if best_row != col {
            for j in 0..k {
                a.swap(col * k + j, best_row * k + j);
            }
        }
        let p = a[col * k + col];
        for row in col + 1..k {
            let f = a[row * k + col] / p;
            a[row * k + col] = f;
            if f != 0.0 {
                for j in col + 1..k {
                    a[row * k + j] -= f * a[col * k + j];
                }
            }
        }
    }
    Ok(())
}

/// Solves A x = b in place (`b` becomes x) with a factorisation from [`factor`].
pub fn solve(a: &[f64], k: usize, piv: &[usize], b: &mut [f64]) {
    for (col, &p) in piv[..k].iter().enumerate() {
        b.swap(col, p);
    }
    for row in 0..k {
        let mut s = b[row];
        for j in 0..row {
            s -= a[row * k + j] * b[j];
        }
        b[row] = s;
    }
    for row in (0..k).rev() {
        let mut s = b[row];
        for j in row + 1..k {
            s -= a[row * k + j] * b[j];
        }
        b[row] = s / a[row * k + row];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_a_system_that_needs_pivoting() {
        let mut a = vec![0.0, 2.0, 1.0, 1.0, 1.0, 0.0, 2.0, 0.0, 3.0];
        let orig = a.clone();
        let mut piv = vec![0; 3];
        factor(&mut a, 3, &mut piv).unwrap();
        let x = [1.0, -2.0, 0.5];
        let mut b: Vec<f64> = (0..3)
            .map(|i| (0..3).map(|j| orig[i * 3 + j] * x[j]).sum())
            .collect();
        solve(&a, 3, &piv, &mut b);
        for i in 0..3 {
            assert!((b[i] - x[i]).abs() < 1e-14);
        }
        let mut s = vec![1.0, 2.0, 2.0, 4.0];
        assert_eq!(factor(&mut s, 2, &mut piv), Err(Singular));
    }
}
