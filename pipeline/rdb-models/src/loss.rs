//! The losses of R, D and B, as tensor functions (differentiable with autodiff).

use burn::prelude::*;
use burn::tensor::activation::log_softmax;

const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// `log sum exp` along `dim`, keeping it (stable: the maximum is taken out first).
pub fn log_sum_exp<const D: usize>(x: Tensor<D>, dim: usize) -> Tensor<D> {
    // Burn broadcasts the size-1 dimension of `max` in the subtraction.
    let max = x.clone().max_dim(dim).detach();
    (x - max.clone()).exp().sum_dim(dim).log() + max
}

/// Negative log-likelihood of `target` under a bivariate Gaussian per row,
/// `mu` and `sigma` `[.., 2]`, `rho` `[.., 1]`; returns `[..]` with the last
/// dimension kept (size 1).
pub fn bivariate_nll<const D: usize>(
    target: Tensor<D>,
    mu: Tensor<D>,
    sigma: Tensor<D>,
    rho: Tensor<D>,
) -> Tensor<D> {
    let last = D - 1;
    let z = (target - mu) / sigma.clone();
    let zx = z.clone().narrow(last, 0, 1);
    let zy = z.narrow(last, 1, 1);
    let one_minus_rho2 = rho.clone().powi_scalar(2).neg().add_scalar(1.0);
    let quad = (zx.clone().powi_scalar(2) + zy.clone().powi_scalar(2)
        - zx.mul(zy).mul(rho).mul_scalar(2.0))
        / one_minus_rho2.clone().mul_scalar(2.0);
    let log_det = sigma.log().sum_dim(last) + one_minus_rho2.log().mul_scalar(0.5);
    quad + log_det.add_scalar(LN_2PI)
}

/// Negative log-likelihood of `target` `[.., L]` under a factorised mixture:
/// `logits`, `mu`, `log_sigma` `[.., L, K]`; returns `[.., L, 1]`.
pub fn mixture_nll<const D: usize, const E: usize>(
    target: Tensor<D>,
    logits: Tensor<E>,
    mu: Tensor<E>,
    log_sigma: Tensor<E>,
) -> Tensor<E> {
    let k = E - 1;
    let x: Tensor<E> = target.unsqueeze_dim(D);
    let log_pi = log_softmax(logits, k);
    let z = (x - mu) / log_sigma.clone().exp();
    let log_n = z.powi_scalar(2).mul_scalar(-0.5) - log_sigma - LN_2PI / 2.0;
    log_sum_exp(log_pi + log_n, k).neg()
}

/// Maximum mean discrepancy between samples `a` `[n, d]` and `b` `[m, d]`
/// with the InfoVAE kernel `k(x, y) = exp(-|x - y|^2 / d^2)` (the
/// mean over dimensions of the squared difference, divided by `d`), as the
/// biased V-statistic `mean k(a, a) + mean k(b, b) - 2 mean k(a, b)`.
pub fn mmd(a: Tensor<2>, b: Tensor<2>) -> Tensor<1> {
    let d = a.dims()[1] as f64;
    let kernel = |x: Tensor<2>, y: Tensor<2>| {
        let xx = x.clone().powi_scalar(2).sum_dim(1); // [n, 1]
        let yy = y.clone().powi_scalar(2).sum_dim(1).transpose(); // [1, m]
        let dist = xx + yy - x.matmul(y.transpose()).mul_scalar(2.0);
        dist.div_scalar(d * d).neg().exp().mean()
    };
    kernel(a.clone(), a.clone()) + kernel(b.clone(), b.clone()) - kernel(a, b).mul_scalar(2.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn device() -> Device {
        crate::cpu_device()
    }

    fn t1(v: &[f64], device: &Device) -> Tensor<2> {
        Tensor::<1>::from_floats(
            v.iter().map(|x| *x as f32).collect::<Vec<_>>().as_slice(),
            device,
        )
        .reshape([1, v.len()])
    }

    fn scalar(t: Tensor<2>) -> f64 {
        f64::from(t.into_scalar::<f32>())
    }

    fn bivariate_closed_form(t: [f64; 2], mu: [f64; 2], s: [f64; 2], rho: f64) -> f64 {
        let (dx, dy) = ((t[0] - mu[0]) / s[0], (t[1] - mu[1]) / s[1]);
        let q = (dx * dx + dy * dy - 2.0 * rho * dx * dy) / (1.0 - rho * rho);
        let density = (-q / 2.0).exp() / (2.0 * PI * s[0] * s[1] * (1.0 - rho * rho).sqrt());
        -density.ln()
    }

    #[test]
    fn bivariate_nll_matches_the_density() {
        let d = device();
        for (t, mu, s, rho) in [
            ([1.0, 2.0], [0.5, 1.0], [0.5, 2.0], 0.3),
            ([0.0, 0.0], [0.0, 0.0], [1.0, 1.0], 0.0),
            ([0.2, -0.4], [0.1, 0.1], [0.05, 0.3], -0.8),
        ] {
            let got = scalar(bivariate_nll(
                t1(&t, &d),
                t1(&mu, &d),
                t1(&s, &d),
                t1(&[rho], &d),
            ));
            let want = bivariate_closed_form(t, mu, s, rho);
            assert!(
                (got - want).abs() < 1e-4 * want.abs().max(1.0),
                "{got} vs {want}"
            );
        }
    }

    #[test]
    fn mixture_nll_matches_the_density() {
        let d = device();
        let (x, logits, mu, sigma): (f64, [f64; 3], [f64; 3], [f64; 3]) =
            (0.3, [0.2, -1.0, 0.5], [0.0, 1.0, -0.5], [0.5, 0.2, 1.5]);
        let z: f64 = logits.iter().map(|l: &f64| l.exp()).sum();
        let density: f64 = (0..3)
            .map(|k| {
                logits[k].exp() / z * (-(x - mu[k]).powi(2) / (2.0 * sigma[k] * sigma[k])).exp()
                    / (sigma[k] * (2.0 * PI).sqrt())
            })
            .sum();
        let log_sigma: Vec<f64> = sigma.iter().map(|s| s.ln()).collect();
        let r = |v: &[f64]| t1(v, &d).reshape([1, 1, v.len()]);
        let got = mixture_nll(t1(&[x], &d), r(&logits), r(&mu), r(&log_sigma));
        let got = f64::from(got.into_scalar::<f32>());
        assert!(
            (got + density.ln()).abs() < 1e-4,
            "{got} vs {}",
            -density.ln()
        );
    }

    #[test]
    fn mmd_is_zero_on_equal_samples_and_matches_the_kernel_sum() {
        let d = device();
        let a = [[0.0, 1.0], [2.0, -1.0]];
        let b = [[0.5, 0.5], [1.0, 1.0], [-1.0, 0.0]];
        let to = |m: &[[f64; 2]]| {
            Tensor::<1>::from_floats(
                m.iter()
                    .flatten()
                    .map(|v| *v as f32)
                    .collect::<Vec<_>>()
                    .as_slice(),
                &d,
            )
            .reshape([m.len(), 2])
        };
        let k = |x: &[f64; 2], y: &[f64; 2]| {
            (-((x[0] - y[0]).powi(2) + (x[1] - y[1]).powi(2)) / 4.0).exp()
        };
        let mean = |x: &[[f64; 2]], y: &[[f64; 2]]| {
            x.iter()
                .flat_map(|p| y.iter().map(move |q| k(p, q)))
                .sum::<f64>()
                / (x.len() * y.len()) as f64
        };
        let want = mean(&a, &a) + mean(&b, &b) - 2.0 * mean(&a, &b);
        let got = f64::from(mmd(to(&a), to(&b)).into_scalar::<f32>());
        assert!((got - want).abs() < 1e-5, "{got} vs {want}");
        assert!(f64::from(mmd(to(&a), to(&a)).into_scalar::<f32>()).abs() < 1e-6);
    }

    /// Central differences of `f` at `x` against autodiff's gradient.
    fn check_gradient(x: Vec<f32>, shape: [usize; 2], f: impl Fn(Tensor<2>) -> Tensor<1>) {
        let plain = device();
        let ad = plain.clone().autodiff();
        let input = Tensor::<1>::from_floats(x.as_slice(), &ad)
            .reshape(shape)
            .require_grad();
        let grads = f(input.clone()).backward();
        let grad: Vec<f32> = input
            .grad(&grads)
            .expect("a gradient")
            .into_data()
            .try_to_vec::<f32>()
            .expect("f32 data");
        let h = 1e-2f32;
        for i in 0..x.len() {
            let eval = |delta: f32| {
                let mut y = x.clone();
                y[i] += delta;
                f64::from(
                    f(Tensor::<1>::from_floats(y.as_slice(), &plain).reshape(shape))
                        .into_scalar::<f32>(),
                )
            };
            let fd = (eval(h) - eval(-h)) / (2.0 * f64::from(h));
            let g = f64::from(grad[i]);
            assert!(
                (fd - g).abs() < 2e-2 * g.abs().max(1.0),
                "element {i}: autodiff {g}, finite difference {fd}"
            );
        }
    }

    #[test]
    fn bivariate_gradients_match_finite_differences() {
        let d = device();
        let target = [0.8f32, -0.3, 0.1, 0.4];
        // Gradient with respect to mu, then to log sigma and atanh rho (how B parameterises them).
        check_gradient(vec![0.5, 0.1, 0.0, 0.2], [2, 2], |mu| {
            let dev = mu.device();
            let t = Tensor::<1>::from_floats(target.as_slice(), &dev).reshape([2, 2]);
            let s =
                Tensor::<1>::from_floats([0.6f32, 0.9, 1.2, 0.4].as_slice(), &dev).reshape([2, 2]);
            let r = Tensor::<1>::from_floats([0.3f32, -0.5].as_slice(), &dev).reshape([2, 1]);
            bivariate_nll(t, mu, s, r).sum()
        });
        check_gradient(vec![-0.5, 0.2, 0.1, -0.9, 0.3, -0.6], [2, 3], |p| {
            let dev = p.device();
            let t = Tensor::<1>::from_floats(target.as_slice(), &dev).reshape([2, 2]);
            let mu =
                Tensor::<1>::from_floats([0.5f32, 0.1, 0.0, 0.2].as_slice(), &dev).reshape([2, 2]);
            let sigma = p.clone().narrow(1, 0, 2).exp();
            let rho = burn::tensor::activation::tanh(p.narrow(1, 2, 1));
            bivariate_nll(t, mu, sigma, rho).sum()
        });
        let _ = d;
    }

    #[test]
    fn mixture_gradients_match_finite_differences() {
        // [logits | mu | log sigma] of one dimension with three components.
        check_gradient(
            vec![0.2, -1.0, 0.5, 0.0, 1.0, -0.5, -0.7, -1.6, 0.4],
            [1, 9],
            |p| {
                let dev = p.device();
                let k = |i: usize| p.clone().narrow(1, 3 * i, 3).reshape([1, 1, 3]);
                let x = Tensor::<1>::from_floats([0.3f32].as_slice(), &dev).reshape([1, 1]);
                mixture_nll(x, k(0), k(1), k(2)).sum()
            },
        );
    }
}
