//! The filter's matrix products, written out so that no large matrix is built or moved: the
//! Joseph-form update in place, and the propagation's products with their accumulators in
//! registers.
//!
//! Every sum runs over its index in increasing order, starting from the first product, as
//! nalgebra's own static-size product does (`y = a_0 b_0`, then `y = a_k b_k + y`), and Rust
//! never contracts `a * b + c` into a fused multiply-add: so each function returns the same
//! bits as the nalgebra expression in its doc (`filter::tests` checks it, bit for bit).

use nalgebra::{Const, Matrix, RawStorage, SMatrix};

/// Runs `f` compiled for AVX2 where the CPU has it (4 lanes instead of SSE2's 2), and as
/// compiled for the baseline x86-64 otherwise. The kernels below are `#[inline(always)]` so
/// that they are compiled into `f` for each. Same operations in the same order either way, so
/// the same bits: FMA is not enabled (and Rust never contracts `a * b + c` into one).
#[inline(always)]
pub(super) fn with_avx2<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx2")]
        fn run<R>(f: impl FnOnce() -> R) -> R {
            f()
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            return unsafe { run(f) };
        }
    }
    f()
}

/// `a * b` (nalgebra's `a * b`, same bits).
#[inline(always)]
pub(super) fn mul<const R: usize, const K: usize, const C: usize, SA, SB>(
    a: &Matrix<f64, Const<R>, Const<K>, SA>,
    b: &Matrix<f64, Const<K>, Const<C>, SB>,
) -> SMatrix<f64, R, C>
where
    SA: RawStorage<f64, Const<R>, Const<K>>,
    SB: RawStorage<f64, Const<K>, Const<C>>,
{
    SMatrix::from_fn_columns(|j| column_sum(a, |k| b[(k, j)]))
}

/// `a * b^T` (nalgebra's `a * b.transpose()`, same bits) without forming `b^T`.
#[inline(always)]
pub(super) fn mul_transpose<const R: usize, const K: usize, const C: usize, SA, SB>(
    a: &Matrix<f64, Const<R>, Const<K>, SA>,
    b: &Matrix<f64, Const<C>, Const<K>, SB>,
) -> SMatrix<f64, R, C>
where
    SA: RawStorage<f64, Const<R>, Const<K>>,
    SB: RawStorage<f64, Const<C>, Const<K>>,
{
    SMatrix::from_fn_columns(|j| column_sum(a, |k| b[(j, k)]))
}

/// Column `a * v` of a product, `v_k = coefficient(k)`: `sum_k a_{., k} v_k` in order of k.
#[inline(always)]
fn column_sum<const R: usize, const K: usize, SA>(a: &Matrix<f64, Const<R>, Const<K>, SA>, coefficient: impl Fn(usize) -> f64) -> [f64; R]
where
    SA: RawStorage<f64, Const<R>, Const<K>>,
{
    let v0 = coefficient(0);
    let mut sum: [f64; R] = std::array::from_fn(|r| a[(r, 0)] * v0);
    for k in 1..K {
        let v = coefficient(k);
        for (r, s) in sum.iter_mut().enumerate() {
            *s += a[(r, k)] * v;
        }
    }
    sum
}

/// A matrix from its columns.
trait FromColumns<const R: usize, const C: usize> {
    fn from_fn_columns(column: impl FnMut(usize) -> [f64; R]) -> Self;
}

impl<const R: usize, const C: usize> FromColumns<R, C> for SMatrix<f64, R, C> {
    #[inline(always)]
    fn from_fn_columns(mut column: impl FnMut(usize) -> [f64; R]) -> Self {
        let mut m = SMatrix::<f64, R, C>::zeros();
        for (j, out) in m.as_mut_slice().chunks_exact_mut(R).enumerate() {
            out.copy_from_slice(&column(j));
        }
        m
    }
}

/// The Joseph-form covariance update `P <- sym((P - K (H P)) - (L H^T) K^T + (K R) K^T)`,
/// `sym(M) = (M + M^T) / 2`, in place and column by column, with no N x N temporary: each
/// entry is `((P_ij - sum_k K_ik (HP)_kj) - sum_k (LH^T)_ik K_jk) + sum_k (KR)_ik K_jk`, the
/// operations (and so the bits) of the dense `0.5 * (Q + Q^T)` with
/// `Q = P - K * HP - LH^T * K^T + KR * K^T`.
#[inline(always)]
pub(super) fn joseph_in_place<const N: usize>(
    p: &mut SMatrix<f64, N, N>,
    k: &SMatrix<f64, N, 3>,
    h_p: &SMatrix<f64, 3, N>,
    l_h_t: &SMatrix<f64, N, 3>,
    k_r: &SMatrix<f64, N, 3>,
) {
    let columns = |m: &SMatrix<f64, N, 3>| -> [[f64; N]; 3] { std::array::from_fn(|c| std::array::from_fn(|i| m[(i, c)])) };
    let (kc, lc, rc) = (columns(k), columns(l_h_t), columns(k_r));
    for (j, column) in p.as_mut_slice().chunks_exact_mut(N).enumerate() {
        let (hp, kj) = ([h_p[(0, j)], h_p[(1, j)], h_p[(2, j)]], [k[(j, 0)], k[(j, 1)], k[(j, 2)]]);
        for (i, entry) in column.iter_mut().enumerate() {
            let k_hp = kc[0][i] * hp[0] + kc[1][i] * hp[1] + kc[2][i] * hp[2];
            let l_h_t_k = lc[0][i] * kj[0] + lc[1][i] * kj[1] + lc[2][i] * kj[2];
            let k_r_k = rc[0][i] * kj[0] + rc[1][i] * kj[1] + rc[2][i] * kj[2];
            *entry = ((*entry - k_hp) - l_h_t_k) + k_r_k;
        }
    }
    super::debug_assert_symmetric(p);
    // Symmetrise: the diagonal is its own mean.
    for j in 0..N {
        for i in 0..j {
            let mean = 0.5 * (p[(i, j)] + p[(j, i)]);
            p[(i, j)] = mean;
            p[(j, i)] = mean;
        }
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Matrix3;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    fn random<const R: usize, const C: usize>(rng: &mut ChaCha8Rng) -> SMatrix<f64, R, C> {
        SMatrix::from_fn(|_, _| rng.gen_range(-1.0..1.0) * 10f64.powi(rng.gen_range(-9..3)))
    }

    /// The products give nalgebra's bits, on views as on owned matrices.
    #[test]
    fn products_are_nalgebras_bit_for_bit() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..20 {
            let (a, b, c) = (random::<6, 37>(&mut rng), random::<43, 43>(&mut rng), random::<6, 37>(&mut rng));
            let view = b.fixed_view::<37, 37>(6, 6);
            assert_eq!(mul(&a, &view), a * view);
            assert_eq!(mul_transpose(&a, &c), a * c.transpose());
            let d = random::<6, 6>(&mut rng);
            assert_eq!(mul(&d, &a), d * a);
            assert_eq!(mul_transpose(&d, &d), d * d.transpose());
        }
    }

    /// The in-place Joseph update gives the bits of the dense expression it replaces.
    #[test]
    fn joseph_in_place_is_the_dense_form_bit_for_bit() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..20 {
            let l = random::<43, 43>(&mut rng);
            let p = l * l.transpose();
            let (k, h_p, l_h_t) = (random::<43, 3>(&mut rng), random::<3, 43>(&mut rng), random::<43, 3>(&mut rng));
            let r = Matrix3::from_diagonal_element(rng.gen_range(1e-8..1e-6));
            let dense = p - k * h_p - l_h_t * k.transpose() + k * r * k.transpose();
            let dense = 0.5 * (dense + dense.transpose());
            let mut in_place = p;
            joseph_in_place(&mut in_place, &k, &h_p, &l_h_t, &(k * r));
            assert_eq!(in_place, dense);
        }
    }
}
