"""Gaussian-process kernels for pose mapping (scikit-learn ``Kernel`` API).

The module provides :class:`ArcSine`, the neural-network ("arcsine") covariance of
Williams (1998) used by the paper to map body-part coefficients between subjects.
"""

from __future__ import annotations

import numpy as np
from sklearn.gaussian_process.kernels import Hyperparameter, Kernel

__all__ = ["ArcSine"]

# Keeps sqrt(1 - u**2) away from zero where |u| is rounded to 1.
_MIN_ONE_MINUS_U2 = 1e-12


def _as_length_scale(length_scale, n_features: int) -> np.ndarray:
    """Validate ``length_scale`` against the data; a scalar or one value per column."""
    scale = np.squeeze(np.asarray(length_scale, dtype=float))
    if scale.ndim > 1:
        raise ValueError("ArcSine: length_scale cannot be of dimension greater than 1")
    if scale.ndim == 1 and scale.shape[0] != n_features:
        raise ValueError(
            f"ArcSine: anisotropic length_scale has {scale.shape[0]} entries but X has "
            f"{n_features} columns"
        )
    if np.any(scale <= 0):
        raise ValueError(f"ArcSine: length_scale must be > 0, got {length_scale!r}")
    return scale


class ArcSine(Kernel):
    r"""Arcsine ("neural network") kernel of Williams (1998).

    With :math:`w_d = 1 / (2 l_d^2)` and bias :math:`b = \sigma_0^2`,

    .. math::
        k(x, x') = \arcsin\left(\frac{\tilde z(x, x')}
        {\sqrt{(1 + \tilde z(x, x))(1 + \tilde z(x', x'))}}\right),
        \qquad \tilde z(x, x') = \sum_d w_d x_d x'_d + b .

    It is the covariance of a one-hidden-layer network with infinitely many erf units
    and Gaussian weights. With ``sigma0=0`` (fixed, the default) it is the form of the
    paper *surface motion capture transfer with Gaussian process regression*; with a
    free ``sigma0`` it is Williams' / GPy's MLP form. Multiply by a
    :class:`~sklearn.gaussian_process.kernels.ConstantKernel` for the signal variance
    :math:`s_f^2` and add a :class:`~sklearn.gaussian_process.kernels.WhiteKernel` for
    noise. The kernel is non-stationary (it depends on the position of the origin):
    feed it centred inputs.

    Equivalent parametrisations (tested numerically):

    - GPy ``GPy.kern.MLP(input_dim, variance=v, weight_variance=w, bias_variance=bb)``
      equals ``ConstantKernel(2 * v / pi) * ArcSine(length_scale=1 / sqrt(2 * w),
      sigma0=sqrt(bb))``; GPy multiplies by :math:`2/\pi`, so
      ``v = pi / 2 * constant_value``. ``ARD=True`` corresponds to an anisotropic
      ``length_scale`` (one entry per ``weight_variance`` entry).
    - GPML ``covNNone`` with ``hyp = [log(ell), log(sf)]`` equals
      ``ConstantKernel(sf**2) * ArcSine(length_scale=ell / sqrt(2), sigma0=1 / ell)``
      (GPML uses the same weight and bias variance :math:`1/\ell^2` and no
      :math:`2/\pi` factor).

    The arguments of the arcsine are clipped to [-1, 1] and the diagonal is computed
    as :math:`\arcsin(p / (1 + p))`, :math:`p = \tilde z(x, x)`, so that it is exact
    and the gradient stays finite.

    Parameters
    ----------
    length_scale : float or ndarray of shape (n_features,), default=1.0
        Length scale :math:`l` of the inputs. A scalar gives the isotropic kernel, an
        array one length scale per input dimension (anisotropic, "ARD").

    sigma0 : float >= 0, default=0.0
        Square root of the bias variance :math:`b`. The paper's kernel has
        ``sigma0=0``.

    length_scale_bounds : pair of floats >= 0 or "fixed", default=(1e-5, 1e5)
        The lower and upper bound on 'length_scale'. If set to "fixed",
        'length_scale' cannot be changed during hyperparameter tuning.

    sigma0_bounds : pair of floats > 0 or "fixed", default="fixed"
        The lower and upper bound on 'sigma0'. The default keeps the paper's
        bias-free kernel; give bounds (e.g. ``(1e-5, 1e5)``, with ``sigma0 > 0``) to
        optimise the bias.

    References
    ----------
    .. [1] Christopher K. I. Williams (1998). "Computation with infinite neural
        networks". Neural Computation 10(5).
    .. [2] Carl Edward Rasmussen, Christopher K. I. Williams (2006). "Gaussian
        Processes for Machine Learning", eq. 4.29. The MIT Press.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn.gaussian_process import GaussianProcessRegressor
    >>> from sklearn.gaussian_process.kernels import ConstantKernel
    >>> from sklmotion.kernels import ArcSine
    >>> rng = np.random.RandomState(0)
    >>> X = rng.normal(size=(40, 2))
    >>> y = np.tanh(X[:, 0]) - 0.5 * X[:, 1]
    >>> kernel = ConstantKernel() * ArcSine(length_scale=1.0)
    >>> gpr = GaussianProcessRegressor(kernel=kernel, alpha=1e-4, random_state=0).fit(X, y)
    >>> gpr.score(X, y) > 0.99
    True
    >>> ArcSine(length_scale=2.0, sigma0=0.5, sigma0_bounds=(1e-3, 10.0))
    ArcSine(length_scale=2, sigma0=0.5)
    """

    def __init__(
        self,
        length_scale=1.0,
        sigma0=0.0,
        length_scale_bounds=(1e-5, 1e5),
        sigma0_bounds="fixed",
    ):
        self.length_scale = length_scale
        self.sigma0 = sigma0
        self.length_scale_bounds = length_scale_bounds
        self.sigma0_bounds = sigma0_bounds

    @property
    def anisotropic(self) -> bool:
        return np.iterable(self.length_scale) and len(self.length_scale) > 1

    @property
    def hyperparameter_length_scale(self) -> Hyperparameter:
        if self.anisotropic:
            return Hyperparameter(
                "length_scale", "numeric", self.length_scale_bounds, len(self.length_scale)
            )
        return Hyperparameter("length_scale", "numeric", self.length_scale_bounds)

    @property
    def hyperparameter_sigma0(self) -> Hyperparameter:
        return Hyperparameter("sigma0", "numeric", self.sigma0_bounds)

    def _weights(self, n_features: int) -> np.ndarray:
        """Per-dimension weight variances w_d = 1 / (2 l_d^2), shape (n_features,)."""
        scale = _as_length_scale(self.length_scale, n_features)
        return np.broadcast_to(0.5 / scale**2, (n_features,))

    def __call__(self, X, Y=None, eval_gradient=False):
        """Return the kernel k(X, Y) and optionally its gradient.

        Parameters
        ----------
        X : ndarray of shape (n_samples_X, n_features)
            Left argument of the returned kernel k(X, Y).

        Y : ndarray of shape (n_samples_Y, n_features), default=None
            Right argument of the returned kernel k(X, Y). If None, k(X, X) is
            evaluated instead.

        eval_gradient : bool, default=False
            Determines whether the gradient with respect to the log of the kernel
            hyperparameters is computed. Only supported when Y is None.

        Returns
        -------
        K : ndarray of shape (n_samples_X, n_samples_Y)
            Kernel k(X, Y).

        K_gradient : ndarray of shape (n_samples_X, n_samples_X, n_dims), optional
            The gradient of k(X, X) with respect to the log of the non-fixed
            hyperparameters, in alphabetical order (``length_scale`` entries, then
            ``sigma0``). Only returned when ``eval_gradient`` is True.
        """
        X = np.atleast_2d(np.asarray(X, dtype=float))
        if Y is not None and eval_gradient:
            raise ValueError("Gradient can only be evaluated when Y is None.")
        w = self._weights(X.shape[1])
        b = float(self.sigma0) ** 2
        Xw = X * w
        p_x = np.einsum("ij,ij->i", Xw, X) + b
        if Y is None:
            p_y = p_x
            z = Xw @ X.T + b
        else:
            Y = np.atleast_2d(np.asarray(Y, dtype=float))
            p_y = np.einsum("ij,ij->i", Y * w, Y) + b
            z = Xw @ Y.T + b
        inv_sqrt_x = 1.0 / np.sqrt(1.0 + p_x)
        inv_sqrt_y = inv_sqrt_x if Y is None else 1.0 / np.sqrt(1.0 + p_y)
        u = z  # z is not needed any more: scale it into u in place
        u *= inv_sqrt_x[:, None]
        u *= inv_sqrt_y[None, :]
        np.clip(u, -1.0, 1.0, out=u)
        if Y is None:
            np.fill_diagonal(u, p_x / (1.0 + p_x))
        K = np.arcsin(u)
        if not eval_gradient:
            return K
        return K, self._gradient(X, Xw, u, p_x, inv_sqrt_x, b)

    def _gradient(self, X, Xw, u, p_x, inv_sqrt_x, b):
        """dK/dlog(theta) of k(X, X), shape (n, n, n_free_hyperparameters)."""
        n = X.shape[0]
        blocks = []
        # g = darcsin(u)/du
        g = np.multiply(u, u)
        np.subtract(1.0, g, out=g)
        np.maximum(g, _MIN_ONE_MINUS_U2, out=g)
        np.sqrt(g, out=g)
        np.reciprocal(g, out=g)
        inv_a = inv_sqrt_x**2  # 1 / (1 + p_x)
        inv_sqrt_axay = np.outer(inv_sqrt_x, inv_sqrt_x) if b else None
        if not self.hyperparameter_length_scale.fixed:
            if self.anisotropic:
                # du/dw_d = x_d y_d / sqrt(a_x a_y) - u/2 (x_d^2/a_x + y_d^2/a_y);
                # dw_d / dlog l_d = -2 w_d.
                sq = X * Xw * inv_a[:, None]  # w_d x_d^2 / a_x, shape (n, d)
                xs = Xw * inv_sqrt_x[:, None]
                grad = xs[:, None, :] * (X * inv_sqrt_x[:, None])[None, :, :]
                grad -= 0.5 * u[:, :, None] * (sq[:, None, :] + sq[None, :, :])
                grad *= -2.0 * g[:, :, None]
                blocks.append(grad)
            else:
                # sum_d of the above: (z - b)/sqrt(a_x a_y) = u - b/sqrt(a_x a_y)
                half_q = 0.5 * (p_x - b) * inv_a  # 1/2 sum_d w_d x_d^2 / a_x
                grad = np.add.outer(-half_q, -half_q)
                grad += 1.0
                grad *= u
                if b:
                    grad -= b * inv_sqrt_axay
                grad *= g
                grad *= -2.0
                blocks.append(grad[:, :, None])
        if not self.hyperparameter_sigma0.fixed:
            # du/db = 1/sqrt(a_x a_y) - u/2 (1/a_x + 1/a_y); db/dlog sigma0 = 2 b.
            if inv_sqrt_axay is None:
                inv_sqrt_axay = np.outer(inv_sqrt_x, inv_sqrt_x)
            grad = inv_sqrt_axay - 0.5 * u * (inv_a[:, None] + inv_a[None, :])
            grad *= 2.0 * b * g
            blocks.append(grad[:, :, None])
        if not blocks:
            return np.empty((n, n, 0))
        return blocks[0] if len(blocks) == 1 else np.dstack(blocks)

    def diag(self, X):
        """Return the diagonal of the kernel k(X, X) without forming K.

        Parameters
        ----------
        X : ndarray of shape (n_samples_X, n_features)
            Left argument of the returned kernel k(X, Y).

        Returns
        -------
        K_diag : ndarray of shape (n_samples_X,)
            Diagonal of kernel k(X, X).
        """
        X = np.atleast_2d(np.asarray(X, dtype=float))
        w = self._weights(X.shape[1])
        p = np.einsum("ij,ij->i", X * w, X) + float(self.sigma0) ** 2
        return np.arcsin(p / (1.0 + p))

    def is_stationary(self) -> bool:
        """Return whether the kernel is stationary (it is not)."""
        return False

    def __repr__(self) -> str:
        if self.anisotropic:
            scale = ", ".join(f"{v:.3g}" for v in np.asarray(self.length_scale, dtype=float))
            scale = f"[{scale}]"
        else:
            scale = f"{float(np.squeeze(self.length_scale)):.3g}"
        return f"{type(self).__name__}(length_scale={scale}, sigma0={float(self.sigma0):.3g})"
