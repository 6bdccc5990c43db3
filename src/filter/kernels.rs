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
    product(a, |k, j| b[(k, j)])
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
    product(a, |k, j| b[(j, k)])
}

/// Output columns formed together: each column's sum is a chain of `K` dependent additions,
/// so a short column (the 6 rows of the navigation block) waits on the adder's latency
/// unless several chains run side by side. Each entry's sum keeps its own order.
const COLUMNS_TOGETHER: usize = 4;

/// `y = a v` for every output column, `v_k = coefficient(k, j)`: each column
/// `sum_k a_{., k} v_k` in order of k, [`COLUMNS_TOGETHER`] columns at a time.
#[inline(always)]
fn product<const R: usize, const K: usize, const C: usize, SA>(a: &Matrix<f64, Const<R>, Const<K>, SA>, coefficient: impl Fn(usize, usize) -> f64) -> SMatrix<f64, R, C>
where
    SA: RawStorage<f64, Const<R>, Const<K>>,
{
    let mut m = SMatrix::<f64, R, C>::zeros();
    let mut columns = m.as_mut_slice().chunks_exact_mut(R * COLUMNS_TOGETHER);
    let mut first = 0;
    for out in columns.by_ref() {
        let sums = column_sums::<R, K, COLUMNS_TOGETHER, SA>(a, |k, w| coefficient(k, first + w));
        for (out, sum) in out.chunks_exact_mut(R).zip(&sums) {
            out.copy_from_slice(sum);
        }
        first += COLUMNS_TOGETHER;
    }
    for (w, out) in columns.into_remainder().chunks_exact_mut(R).enumerate() {
        out.copy_from_slice(&column_sums::<R, K, 1, SA>(a, |k, _| coefficient(k, first + w))[0]);
    }
    m
}

/// `W` columns of `a v`, `v_k = coefficient(k, w)`: `sum_k a_{., k} v_k` in order of k,
/// starting from the first product, as nalgebra's product does.
#[inline(always)]
fn column_sums<const R: usize, const K: usize, const W: usize, SA>(a: &Matrix<f64, Const<R>, Const<K>, SA>, coefficient: impl Fn(usize, usize) -> f64) -> [[f64; R]; W]
where
    SA: RawStorage<f64, Const<R>, Const<K>>,
{
    let mut sums: [[f64; R]; W] = std::array::from_fn(|w| {
        let v0 = coefficient(0, w);
        std::array::from_fn(|r| a[(r, 0)] * v0)
    });
    for k in 1..K {
        for (w, sum) in sums.iter_mut().enumerate() {
            let v = coefficient(k, w);
            for (r, s) in sum.iter_mut().enumerate() {
                *s += a[(r, k)] * v;
            }
        }
    }
    sums
}

/// The Joseph-form covariance update `P <- (I - K H) P (I - K H)^T + K R K^T`, in place and on
/// one triangle. With `L = P - K (H P)` it is `L - (L H^T) K^T + (K R) K^T = L + D K^T`, where
/// `D = K R - L H^T` is given (`N x 3`): zero for the optimal gain in exact arithmetic, and the
/// term that keeps the update right when the gain is not. Entry `(i, j)` is
/// `(P_ij - sum_k K_ik (HP)_kj) + sum_k D_ik K_jk`.
///
/// The result is symmetric in exact arithmetic, so only the upper triangle (`i <= j`) is
/// computed, then mirrored: `P` stays exactly symmetric with half the work. Debug builds also
/// form each lower entry from the `P` before the update and check that it agrees with its
/// mirror to rounding, so an update that is not symmetric is found, not hidden.
#[inline(always)]
pub(super) fn joseph_in_place<const N: usize>(p: &mut SMatrix<f64, N, N>, k: &SMatrix<f64, N, 3>, h_p: &SMatrix<f64, 3, N>, d: &SMatrix<f64, N, 3>) {
    let columns = |m: &SMatrix<f64, N, 3>| -> [[f64; N]; 3] { std::array::from_fn(|c| std::array::from_fn(|i| m[(i, c)])) };
    let (kc, dc) = (columns(k), columns(d));
    let entry_of = |p_ij: f64, i: usize, j: usize| -> f64 {
        let k_hp = kc[0][i] * h_p[(0, j)] + kc[1][i] * h_p[(1, j)] + kc[2][i] * h_p[(2, j)];
        let d_k = dc[0][i] * k[(j, 0)] + dc[1][i] * k[(j, 1)] + dc[2][i] * k[(j, 2)];
        (p_ij - k_hp) + d_k
    };
    for (j, column) in p.as_mut_slice().chunks_exact_mut(N).enumerate() {
        for (i, entry) in column[..=j].iter_mut().enumerate() {
            *entry = entry_of(*entry, i, j);
        }
    }
    if cfg!(debug_assertions) {
        // The lower triangle still holds the P before the update.
        let mut lower = *p;
        for j in 0..N {
            for i in j + 1..N {
                lower[(i, j)] = entry_of(p[(i, j)], i, j);
            }
        }
        super::debug_assert_symmetric(&lower);
    }
    for j in 0..N {
        for i in 0..j {
            p[(j, i)] = p[(i, j)];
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
            assert_eq!(mul_transpose(&view, &a), view * a.transpose());
            assert_eq!(mul(&view, &c.transpose()), view * c.transpose());
            let d = random::<6, 6>(&mut rng);
            assert_eq!(mul(&d, &a), d * a);
            assert_eq!(mul_transpose(&d, &d), d * d.transpose());
        }
    }

    /// The in-place Joseph update is the dense `(I - K H) P (I - K H)^T + K R K^T` to rounding,
    /// for the optimal gain and for one that is not, and exactly symmetric.
    #[test]
    fn joseph_in_place_is_the_dense_form() {
        const N: usize = 43;
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for trial in 0..20 {
            let l = random::<N, N>(&mut rng);
            let p = l * l.transpose() + SMatrix::<f64, N, N>::identity() * 1e-12;
            let h = SMatrix::<f64, 3, N>::from_fn(|r, c| {
                if c == 3 + r {
                    1.0
                } else if c >= 40 {
                    rng.gen_range(-1.0..1.0)
                } else {
                    0.0
                }
            });
            let r = Matrix3::from_diagonal_element(rng.gen_range(1e-8..1e-6));
            let h_p = h * p;
            let s = h_p * h.transpose() + r;
            let optimal = p * h.transpose() * s.try_inverse().unwrap();
            // Every other trial a gain 1 % off the optimal one: the Joseph form must still hold.
            let k = if trial % 2 == 0 { optimal } else { optimal * 1.01 };
            let i_kh = SMatrix::<f64, N, N>::identity() - k * h;
            let dense = i_kh * p * i_kh.transpose() + k * r * k.transpose();
            let l_h_t = (p - k * h_p) * h.transpose();
            let mut in_place = p;
            joseph_in_place(&mut in_place, &k, &h_p, &(k * r - l_h_t));
            assert_eq!(in_place, in_place.transpose());
            for i in 0..N {
                for j in 0..N {
                    let scale = (dense[(i, i)] * dense[(j, j)]).abs().sqrt() + p.amax() * 1e-15;
                    assert!((in_place[(i, j)] - dense[(i, j)]).abs() <= 1e-9 * scale, "trial {trial} ({i}, {j}): {} vs {}", in_place[(i, j)], dense[(i, j)]);
                }
            }
        }
    }
}
