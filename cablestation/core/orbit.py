"""The station on a circular orbit: the gravity gradient to first order in size over orbit radius
(docs/orbit.md), on plain floats.

Frames: the inertial frame is the spin frame at t = 0; the spin frame turns at Ω about its z
axis. The orbit normal is ĥ = (0, -sin β, cos β) (ẑ turned by the tilt β about x), the line of
nodes ê1 = x̂, ê2 = ĥ × ê1 = (0, cos β, sin β), and the local vertical (from the Earth to the
system's centre of mass) is ô(t) = cos u ê1 + sin u ê2 with u = u0 + n t (n the orbit rate, u0
the anomaly at t = 0).

Every function takes and returns floats (3-vectors as three floats), math only, no exceptions:
the numpy path calls them from :meth:`cablestation.nonlinear.Model.rhs`, and the compiled path
from :func:`cablestation.core.kernel.rhs_numba` (:mod:`cablestation.compiled` compiles them with
the rest of the core and binds the kernel's calls to the compiled copies). Matrices are flat,
row-major, at an offset ``k``.
"""

import math


def normal(beta):
    """The orbit normal ĥ = (0, -sin β, cos β) in inertial axes, for the tilt β [rad]."""
    return 0.0, -math.sin(beta), math.cos(beta)


def vertical(t, n, beta, u0):
    """The local vertical ô(t) = cos u ê1 + sin u ê2, u = u0 + n t, in inertial axes."""
    u = u0 + n * t
    su = math.sin(u)
    return math.cos(u), su * math.cos(beta), su * math.sin(beta)


def vertical_spin(t, n, beta, u0, Om):
    """ô(t) in the spin frame's axes, which have turned by Ω t about z since t = 0."""
    ox, oy, oz = vertical(t, n, beta, u0)
    c, s = math.cos(Om * t), math.sin(Om * t)
    return c * ox + s * oy, -s * ox + c * oy, oz


def rotate(M, k, x, y, z):
    """M v for the 3x3 matrix M[k:k + 9] (row-major): a spin-frame vector in body axes for
    M = A or B (spin -> body)."""
    return (M[k] * x + M[k + 1] * y + M[k + 2] * z,
            M[k + 3] * x + M[k + 4] * y + M[k + 5] * z,
            M[k + 6] * x + M[k + 7] * y + M[k + 8] * z)


def relative_force(mu, n, ox, oy, oz, Rx, Ry, Rz):
    """The gravity-gradient force on the relative position R (reduced mass μ) [N],
    F = μ n² (3 (ô·R) ô - R), in the axes of ô and R."""
    k = mu * n * n
    d = 3.0 * (ox * Rx + oy * Ry + oz * Rz)
    return k * (d * ox - Rx), k * (d * oy - Ry), k * (d * oz - Rz)


def body_torque(n, I, k, ox, oy, oz):
    """The gravity-gradient torque on a body about its centre [N m], τ = 3 n² ô × (I ô), with ô
    in the body's axes and its inertia I[k:k + 9] (row-major) there."""
    hx, hy, hz = rotate(I, k, ox, oy, oz)
    c = 3.0 * n * n
    return c * (oy * hz - oz * hy), c * (oz * hx - ox * hz), c * (ox * hy - oy * hx)


def relative_potential(mu, n, ox, oy, oz, Rx, Ry, Rz):
    """The potential of :func:`relative_force`: ½ μ n² (R² - 3 (ô·R)²) [J]."""
    d = ox * Rx + oy * Ry + oz * Rz
    return 0.5 * mu * n * n * (Rx * Rx + Ry * Ry + Rz * Rz - 3.0 * d * d)


def body_potential(n, I, k, ox, oy, oz):
    """The potential of :func:`body_torque`: (3/2) n² ô·I ô [J] (ô in body axes)."""
    hx, hy, hz = rotate(I, k, ox, oy, oz)
    return 1.5 * n * n * (ox * hx + oy * hy + oz * hz)


def jacobi(E, V, n, beta, Hx, Hy, Hz):
    """The Jacobi integral J = E + V - n ĥ·H [J]: E the energy (kinetic, inertial velocities, plus
    the cables' strain energy), V the gravity-gradient potential, H the inertial angular
    momentum about the centre of mass (inertial axes)."""
    hx, hy, hz = normal(beta)
    return E + V - n * (hx * Hx + hy * Hy + hz * Hz)

