"""The skin shell's elastic energy: StVK membrane, hinge bending, Pasternak foundation.

All terms are pure JAX functions of the skin's displacement from the flesh
surface under it (``d = x - q``, per vertex), so the unknowns stay small
numbers and the solve keeps its precision in float32 too.

* Membrane (per triangle, St. Venant–Kirchhoff in the first fundamental form):
  with ā the rest metric and a the current one, E = ½(ā⁻¹a - I) and
  W = h Ā [α/2 (tr E)² + β tr E²], α = E_s ν_s/(1-ν_s²), β = E_s/(2(1+ν_s)).
  Under uniaxial plane strain this is ½ Ē_s h ε² per area, as a film's.
* Bending (per interior edge): ½ B |ē|²/Ā_e (θ - θ̄)², θ the signed dihedral
  angle, Ā_e the two faces' rest area, B = Ē_s h³/12. Measured on equilateral
  periodic meshes (tests/test_shell_flat.py): Σ |e|²/A_e θ² equals ∫ κ² of a
  cylindrical wave to 0.2 % in every direction at 64 vertices a wavelength, so
  this is the plate's ½ B κ² per area. (The naive estimate from the centroids'
  normals gives half that: the piecewise-linear surface also kinks across edges
  parallel to the wave.) Its Gaussian-curvature part integrates to a constant
  on a closed skin.
* Volume (a closed skin): ½ (K_b/V) ΔV², the flesh's cells resisting a change of
  the volume the skin encloses (a rank-one term: the Newton solver adds it by
  Sherman–Morrison, not into the sparse pattern).
* Foundation (per vertex and triangle of the flesh surface): Winkler springs
  ½ K |d|² per area plus a Pasternak shear layer ½ G |∇d|², K and G from
  `BucklingTheory` (the half-space's tangent at the wrinkle wavenumber) of the
  flesh under each vertex (`bed_stiffness`: a softened flesh is a softer bed).

Each term is a sum of an element energy (`membrane_element`, `hinge_element`,
`shear_element`, and the springs per vertex): the Newton solver's Hessians are
those functions' own (`jax.hessian`; a hinge's through its energy's own function
of the dihedral angle, `hinge_angle_energy`, by the chain rule on the angle's
closed-form gradient and Hessian, `dihedral_angle_derivatives`, which are geometry, tested equal
to autodiff), not a second copy of the physics.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from ._mesh import ShellMesh
from .._buckling import BucklingTheory


class ShellRest(eqx.Module):
    """Rest geometry of the skin, computed once from its rest vertices (NumPy in, arrays out).

    Attributes:
        faces: (F, 3). hinges: (H, 4). face_wrap: (F, 3, 2). hinge_wrap: (H, 4, 2).
        inv_metric: (F, 2, 2) ā⁻¹ of each face at rest.
        area: (F,) rest areas Ā.
        hinge_weight: (H,) |ē|²/Ā_e (times B gives the bending weight).
        rest_angle: (H,) rest dihedral angles θ̄.
    """

    faces: Int[Array, "F 3"]
    hinges: Int[Array, "H 4"]
    face_wrap: Float[Array, "F 3 2"]
    hinge_wrap: Float[Array, "H 4 2"]
    inv_metric: Float[Array, "F 2 2"]
    area: Float[Array, " F"]
    hinge_weight: Float[Array, " H"]
    rest_angle: Float[Array, " H"]

    @classmethod
    def build(cls, mesh: ShellMesh, vertices: np.ndarray, periods: np.ndarray | None = None, dtype="float64") -> "ShellRest":
        """Rest data of ``mesh`` at ``vertices`` (V, 3); ``periods`` (2, 3) for periodic patches."""
        v = np.asarray(vertices, np.float64)
        p = np.zeros((2, 3)) if periods is None else np.asarray(periods, np.float64)
        corners = v[mesh.faces] + mesh.face_wrap @ p
        inv_metric, area = _metric(corners, np)
        hc = v[mesh.hinges] + mesh.hinge_wrap @ p
        edge = hc[:, 1] - hc[:, 0]
        hinge_area = area[mesh.hinge_faces].sum(1)
        weight = np.einsum("hi,hi->h", edge, edge) / hinge_area
        angle = _dihedral(hc, np)
        as_ = lambda a: jnp.asarray(a, dtype)  # noqa: E731
        return cls(jnp.asarray(mesh.faces), jnp.asarray(mesh.hinges), as_(mesh.face_wrap), as_(mesh.hinge_wrap),
                   as_(inv_metric), as_(area), as_(weight), as_(angle))


class Foundation(eqx.Module):
    """The flesh surface the skin lies on, and how stiffly it holds the skin, for one relaxation.

    Attributes:
        anchors: (V, 3) flesh-surface point under each skin vertex.
        periods: (2, 3) current period vectors (zeros on a closed skin).
        inv_metric: (F, 2, 2) inverse metric of the anchor triangles (for ∇d).
        area: (F,) anchor triangle areas.
        vertex_area: (V,) a third of the areas of the anchor triangles at each vertex.
        normals: (V, 3) unit normals of the anchor surface (area-weighted).
        winkler: (V,) the bed's springs K at each vertex, Pa/m (`BucklingTheory.winkler_stiffness`
            of the flesh under it).
        shear: (F,) the bed's shear layer G on each face, N/m (the mean of its vertices').
        volume_stiffness: K_b / V, Pa/m³: the flesh's resistance to a change of the
            volume the skin encloses (0: none, as on a periodic patch).
    """

    anchors: Float[Array, "V 3"]
    periods: Float[Array, "2 3"]
    inv_metric: Float[Array, "F 2 2"]
    area: Float[Array, " F"]
    vertex_area: Float[Array, " V"]
    normals: Float[Array, "V 3"]
    winkler: Float[Array, " V"]
    shear: Float[Array, " F"]
    volume_stiffness: Float[Array, ""]

    @property
    def volume_weights(self) -> Float[Array, "V 3"]:
        """(V, 3) A_v n_v: the volume the skin encloses changes by Σ A_v n_v · d_v."""
        return self.vertex_area[:, None] * self.normals

    @property
    def push_back(self) -> Float[Array, " V"]:
        """(V,) the force, N, with which the flesh resists a one-metre dent at each vertex (2 K A_v = ½ Ē_f k A_v)."""
        return 2.0 * self.winkler * self.vertex_area


def bed_stiffness(material: "ShellMaterial", flesh_modulus=None):
    """The Pasternak bed's ``(K, G)`` for the skin of ``material`` on flesh of Young's modulus ``flesh_modulus``.

    ``flesh_modulus`` (V,) per vertex, Pa, or None (the material's own): each
    vertex's bed is the half-space's tangent at its own wrinkle wavenumber
    k = (Ē_f / 4B)^(1/3), so K = Ē_f k / 4 and G = Ē_f / (4 k) (`BucklingTheory`).
    Differentiable in ``flesh_modulus``.
    """
    th = material.theory
    if flesh_modulus is not None:  # the same formulas, over an array of moduli
        th = dataclasses.replace(th, flesh_modulus_pa=jnp.asarray(flesh_modulus))
    return jnp.asarray(th.winkler_stiffness), jnp.asarray(th.pasternak_shear)


def make_foundation(rest: ShellRest, anchors, periods=None, *, material: "ShellMaterial", flesh_modulus=None,
                    bulk_modulus=None) -> Foundation:
    """The `Foundation` of anchor positions ``anchors`` (V, 3) (and ``periods`` (2, 3)).

    ``flesh_modulus``: (V,) Young's modulus of the flesh under each vertex, Pa
    (None: ``material.flesh_modulus`` everywhere); see `bed_stiffness`.
    ``bulk_modulus``: the flesh's volumetric stiffness K_b, Pa, on a closed skin:
    the skin cannot lift off the flesh as a whole without changing the volume of
    the flesh's cells (whose water sets it), which costs ½ K_b ΔV² / V, V the
    volume the anchors enclose (None: no such term, as on an open or periodic patch).
    """
    dtype = rest.area.dtype
    anchors = jnp.asarray(anchors, dtype)
    periods = jnp.zeros((2, 3), dtype) if periods is None else jnp.asarray(periods, dtype)
    return _foundation(rest, anchors, periods, material, None if flesh_modulus is None else jnp.asarray(flesh_modulus, dtype),
                       None if bulk_modulus is None else jnp.asarray(bulk_modulus, dtype))


@eqx.filter_jit  # one program (op by op it was ~45, each compiled on its own: ~1.2 s of a shell run's start)
def _foundation(rest: ShellRest, anchors, periods, material: "ShellMaterial", flesh_modulus, bulk_modulus) -> Foundation:
    corners = anchors[rest.faces] + rest.face_wrap @ periods
    inv_metric, area = _metric(corners, jnp)
    vertex_area = jnp.zeros(anchors.shape[0], anchors.dtype).at[rest.faces.reshape(-1)].add(jnp.repeat(area / 3.0, 3))
    face_n = jnp.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    n = jnp.zeros_like(anchors).at[rest.faces.reshape(-1)].add(jnp.repeat(face_n, 3, axis=0))
    n = n / jnp.linalg.norm(n, axis=-1, keepdims=True)
    k, g = bed_stiffness(material, flesh_modulus)
    v = anchors.shape[0]
    winkler = jnp.broadcast_to(jnp.asarray(k, anchors.dtype), (v,))
    shear = jnp.broadcast_to(jnp.asarray(g, anchors.dtype), (v,))[rest.faces].mean(-1)
    if bulk_modulus is None:
        volume_stiffness = jnp.zeros((), anchors.dtype)
    else:
        volume = jnp.sum(jnp.einsum("fi,fi->f", corners[:, 0], jnp.cross(corners[:, 1], corners[:, 2]))) / 6.0
        volume_stiffness = bulk_modulus / volume
    return Foundation(anchors, periods, inv_metric, area, vertex_area, n, winkler, shear, volume_stiffness)


class ShellMaterial(eqx.Module):
    """Material of the skin and the flesh under it (SI units); the stiffnesses the energy uses.

    Attributes:
        thickness: h, m. skin_modulus: E_s, Pa. skin_poisson: ν_s.
        flesh_modulus: E_f, Pa. flesh_poisson: ν_f.
    """

    thickness: float = eqx.field(static=True)
    skin_modulus: float = eqx.field(static=True)
    skin_poisson: float = eqx.field(static=True)
    flesh_modulus: float = eqx.field(static=True)
    flesh_poisson: float = eqx.field(static=True)

    @property
    def theory(self) -> BucklingTheory:
        return BucklingTheory(float(self.thickness), float(self.skin_modulus), float(self.skin_poisson),
                              float(self.flesh_modulus), float(self.flesh_poisson))


def _metric(corners, xp):
    e1 = corners[:, 1] - corners[:, 0]
    e2 = corners[:, 2] - corners[:, 0]
    g11 = (e1 * e1).sum(-1)
    g12 = (e1 * e2).sum(-1)
    g22 = (e2 * e2).sum(-1)
    det = g11 * g22 - g12 * g12
    inv = xp.stack([xp.stack([g22, -g12], -1), xp.stack([-g12, g11], -1)], -2) / det[:, None, None]
    return inv, 0.5 * xp.sqrt(det)


def _dihedral(hc, xp):
    """Signed dihedral angle at each hinge [i, j, k, l] (0 when flat)."""
    xi, xj, xk, xl = hc[:, 0], hc[:, 1], hc[:, 2], hc[:, 3]
    e = xj - xi
    n1 = xp.cross(e, xk - xi)
    n2 = xp.cross(xl - xi, e)
    # atan2 of (|n1||n2| sin θ, |n1||n2| cos θ): no normalisation, smooth wherever the faces are.
    s = (xp.cross(n1, n2) * e).sum(-1) / xp.sqrt((e * e).sum(-1))
    c = (n1 * n2).sum(-1)
    return xp.arctan2(s, c)


# Element energies: each term of the shell energy is a sum of one of these over its elements, so
# the total (`shell_energy`) and the per-element Hessians of the Newton solver (`_newton`) are the
# same functions.

def membrane_element(c, inv_metric, area, scale, lame_h) -> Float[Array, ""]:
    """StVK membrane energy of one face, J: corners ``c`` (3, 3) now, rest ``inv_metric`` (2, 2) and
    ``area``, rest-length factor ``scale``, ``lame_h`` = (α h, β h)."""
    e1, e2 = c[1] - c[0], c[2] - c[0]
    a = jnp.stack([jnp.stack([e1 @ e1, e1 @ e2]), jnp.stack([e1 @ e2, e2 @ e2])])
    s2 = scale * scale
    strain = 0.5 * (inv_metric @ a / s2 - jnp.eye(2, dtype=c.dtype))
    tr = strain[0, 0] + strain[1, 1]
    return area * s2 * (0.5 * lame_h[0] * tr * tr + lame_h[1] * jnp.sum(strain * strain.T))


def dihedral_angle(c) -> Float[Array, ""]:
    """The signed dihedral angle of one hinge [i, j, k, l] with corners ``c`` (4, 3) (0 when flat)."""
    return _dihedral(c[None], jnp)[0]


def _cross(p, q):
    """p × q of (3, H) vectors, hinge by hinge."""
    return jnp.stack([p[1] * q[2] - p[2] * q[1], p[2] * q[0] - p[0] * q[2], p[0] * q[1] - p[1] * q[0]])


def _skew(a):
    """(3, 3, H) the cross-product matrices of (3, H) vectors: _skew(a)[:, :, h] @ b = a × b."""
    zero = jnp.zeros_like(a[0])
    return jnp.stack([jnp.stack([zero, -a[2], a[1]]), jnp.stack([a[2], zero, -a[0]]), jnp.stack([-a[1], a[0], zero])])


def _matmul(p, q):
    """(3, 3, H) @ (3, 3, H), hinge by hinge (three products summed: XLA's CPU reduction over the middle
    axis of a (3, 3, 3, H) product cost 2.6x as much)."""
    return p[:, 0, None] * q[None, 0] + p[:, 1, None] * q[None, 1] + p[:, 2, None] * q[None, 2]


def _outer(p, q):
    return p[:, None] * q[None, :]


class _HingeFrame(NamedTuple):
    """What θ's gradient and Hessian share, per hinge (arrays (3, H) or (H,)): the edge e = x_j - x_i,
    the wings w_k, w_l from x_i, the faces' normals n₁ = e × w_k, n₂ = w_l × e and their squared
    lengths, |e|², |e|, the wings' gradients g_k, g_l and their positions a_k, a_l along the edge."""

    e: jax.Array
    wk: jax.Array
    wl: jax.Array
    n1: jax.Array
    n2: jax.Array
    s1: jax.Array
    s2: jax.Array
    ee: jax.Array
    length: jax.Array
    gk: jax.Array
    gl: jax.Array
    ak: jax.Array
    al: jax.Array


def _hinge_frame(x) -> _HingeFrame:
    xi, xj, xk, xl = (x[3 * v:3 * v + 3] for v in range(4))
    e, wk, wl = xj - xi, xk - xi, xl - xi
    n1, n2 = _cross(e, wk), _cross(wl, e)
    s1, s2 = jnp.sum(n1 * n1, 0), jnp.sum(n2 * n2, 0)
    ee = jnp.sum(e * e, 0)
    length = jnp.sqrt(ee)
    return _HingeFrame(e, wk, wl, n1, n2, s1, s2, ee, length, -(length / s1) * n1, -(length / s2) * n2,
                       jnp.sum(wk * e, 0) / ee, jnp.sum(wl * e, 0) / ee)


def dihedral_angle_derivatives(x) -> tuple:
    """∇θ and ∇²θ of the signed dihedral angle (`dihedral_angle`) of H hinges at once, in closed form,
    from one pass: ``(gradient (12, H), blocks)``. ``x`` (12, H): row 3 v + c holds component c of
    hinge corner v (of [i, j, k, l]); ``blocks[a][b]`` (3, 3, H) is ∂²θ/∂x_a∂x_b for corners a, b
    (the gradient's Jacobian).

    The gradient: each wing vertex moves θ along its face's normal over its height above the edge,
    ∇_k θ = -|e| n₁/|n₁|², ∇_l θ = -|e| n₂/|n₂|² (n₁ = e × (x_k - x_i), n₂ = (x_l - x_i) × e,
    e = x_j - x_i); the edge's ends take the rest so that θ is invariant to translation and
    rotation: with a = (x - x_i)·e/|e|² of each wing, ∇_j θ = -(a_k ∇_k θ + a_l ∇_l θ) and
    ∇_i θ = -((1 - a_k) ∇_k θ + (1 - a_l) ∇_l θ).

    θ depends on the corners only through e = x_j - x_i, w_k = x_k - x_i and w_l = x_l - x_i, so each
    gradient block is differentiated in those three and the corners' columns follow (x_j ↔ e, x_k ↔ w_k,
    x_l ↔ w_l, x_i ↔ minus their sum). With P₁ = I - 2 n₁n₁ᵀ/s₁ and [a]ₓ the cross-product matrix
    (P₂ likewise):
    ∂g_k/∂w_k = -(|e|/s₁) P₁[e]ₓ, ∂g_k/∂e = -n₁eᵀ/(|e| s₁) + (|e|/s₁) P₁[w_k]ₓ;
    ∂g_l/∂w_l = (|e|/s₂) P₂[e]ₓ, ∂g_l/∂e = -n₂eᵀ/(|e| s₂) - (|e|/s₂) P₂[w_l]ₓ;
    g_j = -(a_k g_k + a_l g_l) by the product rule, with ∂a/∂w = eᵀ/|e|², ∂a/∂e = (w - 2 a e)ᵀ/|e|²;
    and g_i = -(g_j + g_k + g_l). Element-wise passes over the hinges, cheaper than forward-mode
    passes through the gradient; blocks, so that a caller combines them before writing one array.
    Tested equal to `jax.grad` and `jax.hessian` of `dihedral_angle`.
    """
    f = _hinge_frame(x)
    eye = jnp.eye(3, dtype=x.dtype)[:, :, None]
    p1 = eye - (2.0 / f.s1) * _outer(f.n1, f.n1)
    p2 = eye - (2.0 / f.s2) * _outer(f.n2, f.n2)
    se = _skew(f.e)
    k_wk = -(f.length / f.s1) * _matmul(p1, se)
    k_e = -_outer(f.n1, f.e) / (f.length * f.s1) + (f.length / f.s1) * _matmul(p1, _skew(f.wk))
    l_wl = (f.length / f.s2) * _matmul(p2, se)
    l_e = -_outer(f.n2, f.e) / (f.length * f.s2) - (f.length / f.s2) * _matmul(p2, _skew(f.wl))
    j_e = -(_outer(f.gk, (f.wk - 2.0 * f.ak * f.e) / f.ee) + f.ak * k_e
            + _outer(f.gl, (f.wl - 2.0 * f.al * f.e) / f.ee) + f.al * l_e)
    j_wk = -(_outer(f.gk, f.e / f.ee) + f.ak * k_wk)
    j_wl = -(_outer(f.gl, f.e / f.ee) + f.al * l_wl)
    # Each block is materialised once: XLA would otherwise recompute the shared terms in every output's fusion.
    j_e, j_wk, j_wl, k_e, k_wk, l_e, l_wl = jax.lax.optimization_barrier((j_e, j_wk, j_wl, k_e, k_wk, l_e, l_wl))
    zeros = jnp.zeros_like(k_e)
    by_wing = {"j": (j_e, j_wk, j_wl), "k": (k_e, k_wk, zeros), "l": (l_e, zeros, l_wl)}
    by_wing["i"] = tuple(-(a + b + c) for a, b, c in zip(*by_wing.values()))
    blocks = [[-(d_e + d_wk + d_wl), d_e, d_wk, d_wl] for d_e, d_wk, d_wl in (by_wing[b] for b in "ijkl")]
    gradient = jnp.concatenate([-((1.0 - f.ak) * f.gk + (1.0 - f.al) * f.gl), -(f.ak * f.gk + f.al * f.gl), f.gk, f.gl])
    return gradient, blocks


def hinge_angle_energy(theta, weight, rest_angle, bending) -> Float[Array, ""]:
    """Bending energy of a hinge at dihedral angle ``theta``, J: ½ B ``weight`` (ψ(θ) - ψ(θ̄))², ψ(θ) = 2 tan(θ/2).

    ψ is θ to third order (ψ = θ + θ³/12 + …), so small bends cost the classic ½ B w (θ - θ̄)²,
    but it grows without bound as a hinge folds flat onto itself (θ → ±π): the two faces of a
    hinge share an edge, so no contact barrier keeps them apart, and without this a fold could
    close to π, where the signed angle wraps round and the energy's gradient jumps. (The same
    tangent measure of a discrete bend as the curvature 2 tan(φ/2) of discrete elastic rods,
    Bergou et al., SIGGRAPH 2008, and libshell's tangent mid-edge formulation.)
    """
    dpsi = 2.0 * (jnp.tan(0.5 * theta) - jnp.tan(0.5 * rest_angle))
    return 0.5 * bending * weight * dpsi * dpsi


def hinge_element(c, weight, rest_angle, bending) -> Float[Array, ""]:
    """Bending energy of one hinge [i, j, k, l], J: corners ``c`` (4, 3), ``weight`` |ē|²/Ā_e, rest angle θ̄, B."""
    return hinge_angle_energy(dihedral_angle(c), weight, rest_angle, bending)


def shear_element(dd, inv_metric, area, shear) -> Float[Array, ""]:
    """Pasternak shear-layer energy of one face, J: ½ G A |∇d|² of its corners' displacements ``dd`` (3, 3)."""
    g1, g2 = dd[1] - dd[0], dd[2] - dd[0]
    m = inv_metric
    return 0.5 * shear * area * jnp.sum(m[0, 0] * g1 * g1 + 2.0 * m[0, 1] * g1 * g2 + m[1, 1] * g2 * g2)


def lame_h(material: ShellMaterial):
    """(α h, β h) of the skin's StVK membrane, N/m."""
    e, nu, h = material.skin_modulus, material.skin_poisson, material.thickness
    return jnp.asarray([h * e * nu / (1.0 - nu * nu), h * e / (2.0 * (1.0 + nu))])


def face_corners(rest: ShellRest, foundation: Foundation, d):
    """(F, 3, 3) the skin's face corners at displacement ``d``."""
    return foundation.anchors[rest.faces] + rest.face_wrap @ foundation.periods + d[rest.faces]


def hinge_corners(rest: ShellRest, foundation: Foundation, d):
    """(H, 4, 3) the skin's hinge corners at displacement ``d``."""
    return foundation.anchors[rest.hinges] + rest.hinge_wrap @ foundation.periods + d[rest.hinges]


def membrane_energy(rest: ShellRest, foundation: Foundation, material: ShellMaterial, d, rest_scale) -> Float[Array, ""]:
    """StVK membrane energy, J. ``rest_scale`` (F,) multiplies each face's rest lengths."""
    per_face = jax.vmap(membrane_element, (0, 0, 0, 0, None))
    return jnp.sum(per_face(face_corners(rest, foundation, d), rest.inv_metric, rest.area, rest_scale, lame_h(material)))


def bending_energy(rest: ShellRest, foundation: Foundation, material: ShellMaterial, d) -> Float[Array, ""]:
    """Hinge bending energy, J (uniform rest scaling leaves it unchanged)."""
    per_hinge = jax.vmap(hinge_element, (0, 0, 0, None))
    return jnp.sum(per_hinge(hinge_corners(rest, foundation, d), rest.hinge_weight, rest.rest_angle,
                             material.theory.bending_stiffness))


def foundation_energy(rest: ShellRest, foundation: Foundation, material: ShellMaterial, d) -> Float[Array, ""]:
    """Pasternak foundation energy, J: ½ Σ K_v A_v |d_v|² + ½ Σ G_t A_t |∇d|²_t."""
    springs = 0.5 * jnp.sum(foundation.winkler * foundation.vertex_area * (d * d).sum(-1))
    per_face = jax.vmap(shear_element)
    return springs + jnp.sum(per_face(d[rest.faces], foundation.inv_metric, foundation.area, foundation.shear))


def volume_energy(foundation: Foundation, d) -> Float[Array, ""]:
    """½ (K_b / V) ΔV², ΔV = Σ A_v n_v · d_v: the flesh's cells resisting the skin's lifting off as a whole, J."""
    dv = jnp.sum(foundation.volume_weights * d)
    return 0.5 * foundation.volume_stiffness * dv * dv


def shell_energy(rest: ShellRest, foundation: Foundation, material: ShellMaterial, d, rest_scale) -> Float[Array, ""]:
    """Total elastic energy of the skin at displacement ``d`` (V, 3) from its anchors, J."""
    return (membrane_energy(rest, foundation, material, d, rest_scale) + bending_energy(rest, foundation, material, d)
            + foundation_energy(rest, foundation, material, d) + volume_energy(foundation, d))
