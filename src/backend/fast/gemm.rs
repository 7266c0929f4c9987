//! The one call into the `gemm` crate (pure Rust, runtime-dispatched AVX2/AVX-512/NEON kernels):
//! row-major `C = A B` on slices whose lengths are checked against the strides first, so the
//! raw-pointer call below cannot read or write outside them.

/// `c[i * ldc + j] = sum_p a[i * lda + p] * b[p * n + j]` for `i < m`, `j < n`, `p < k`.
pub fn matmul(m: usize, n: usize, k: usize, a: &[f32], lda: usize, b: &[f32], c: &mut [f32], ldc: usize) {
    if m == 0 || n == 0 {
        return;
    }
    assert!(k == 0 || (lda >= k && a.len() >= (m - 1) * lda + k), "matmul: A is {} values for {m}x{k} rows of {lda}", a.len());
    assert!(b.len() >= k * n, "matmul: B is {} values for {k}x{n}", b.len());
    assert!(ldc >= n && c.len() >= (m - 1) * ldc + n, "matmul: C is {} values for {m}x{n} rows of {ldc}", c.len());
    if k == 0 {
        for i in 0..m {
            c[i * ldc..i * ldc + n].fill(0.0);
        }
        return;
    }
    // SAFETY: every element the call reads (A: rows i < m at i * lda, columns < k; B: k x n
    // dense) and writes (C: rows i < m at i * ldc, columns < n) lies inside the slices, as the
    // asserts above check; the three slices cannot overlap (one is borrowed mutably).
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            ldc as isize,
            false,
            a.as_ptr(),
            1,
            lda as isize,
            b.as_ptr(),
            1,
            n as isize,
            0.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        )
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matmul_of_strided_rows_is_the_plain_product() {
        let (m, n, k, lda, ldc) = (5, 3, 4, 7, 6);
        let a: Vec<f32> = (0..m * lda).map(|i| (i % 11) as f32 - 5.0).collect();
        let b: Vec<f32> = (0..k * n).map(|i| (i % 5) as f32 * 0.5).collect();
        let mut c = vec![9.0f32; m * ldc];
        matmul(m, n, k, &a, lda, &b, &mut c, ldc);
        for i in 0..m {
            for j in 0..n {
                let want: f32 = (0..k).map(|p| a[i * lda + p] * b[p * n + j]).sum();
                assert!((c[i * ldc + j] - want).abs() < 1e-4, "({i}, {j})");
            }
            assert_eq!(c[i * ldc + n], 9.0, "columns past n untouched");
        }
    }
}
