r"""End-effector dynamic parameters by look-up and by multivariable approximation (sections 9-11).

The paper avoids computing the EEDPs from the full model at every tick, either by storing
them over configuration space and looking them up (section 9) or by approximating them with
polynomials (section 11). This module reproduces both for the PUMA 560's flange, and measures
them against the exact computation (:mod:`cosmos.control.eedp`).

**What is approximated.** By the dynamic properties of section 10: joint 1 turns about the
vertical, along which gravity acts, so the EEDPs expressed in a frame turning with joint 1 do
not depend on :math:`q_1`; and the flange's EEDPs do not depend on :math:`q_6` (link 6 is
symmetric about its axis). They are functions of :math:`q^* = (q_2, q_3, q_4, q_5)`, and at any
:math:`q` they follow from their values at :math:`(0, q^*)` by the rotation
:math:`R = \operatorname{diag}(R_z(q_1), R_z(q_1))`:
:math:`\Lambda = R \Lambda^* R^T,\ p = R p^*,\ \mu = R \mu^*`. The EEDPs are

- the 21 elements of :math:`\Lambda^*` (symmetric 6x6),
- the 6 of :math:`p^*`,
- and the Coriolis and centrifugal ones: :math:`\mu^*` is a quadratic form of the joint
  rates, :math:`\mu^* = \sum_{a \le b} C_{ab}(q^*)\, \dot q_a \dot q_b`, so its EEDPs are the
  21 x 6 = 126 elements of the :math:`C_{ab}` (the paper's :math:`\tilde B, \tilde C`):

153 in all (the paper counts "about 60" for its formulation).

**Look-up** (section 9): a grid of ``levels`` values per coordinate of :math:`q^*`, the EEDPs
stored at every grid point, the nearest one returned.

**Polynomials** (section 11, eq. 42): for each node of a grid over :math:`(q_4, q_5)`, each
EEDP is the least-squares polynomial of total degree :math:`\le k` in :math:`(r_0, z_0)` — the
distance from the shoulder (the origin of frame R1) to the wrist centre (of R4) and its
vertical component — over samples of :math:`(q_2, q_3)`; the nearest node's polynomial is
evaluated.

**The reference** is the uncapped EEDPs: the exact computation with the controller's own cap on
the effective inertia (:data:`REFERENCE_MAX_INERTIA`, 10^5 kg), which over the domain never
acts (the scaled Lambda's largest eigenvalue there is 250 kg); a sample where it would act is
refused (:class:`CappedSamples`), so that no fit follows the cap's non-smooth function.

**The domain** is where the programs of this arm work, the wrist in front of the shoulder:
:math:`q_2 \in [-10, 90]` deg, :math:`q_3 \in [-210, -120]` deg, :math:`q_4 \in [-90, 90]`
deg and :math:`30 \le |q_5| \le 95` deg. Its edges keep away from where (r0, z0) stop being
good coordinates or the EEDPs grow without bound: the straight elbow (q3 = -87.31 deg, not
-90: the forearm's offset a3 tilts it by atan(a3 / d4) = 2.69 deg; a singularity, and where the
two elbow branches meet at the same (r0, z0)), the wrist above the shoulder (where z0 folds
over: two q2 give one (r0, z0)) and the wrist singularity (q5 = 0). The wrist's bound is
measured (``cosmos eedp study``, docs/eedp.md): Lambda grows as 1 / sin^2 q5 towards q5 = 0
(its largest scaled eigenvalue over 20000 samples: 395 kg with |q5| >= 20 deg, 250 kg with
|q5| >= 30 deg, 214 kg with |q5| >= 40 deg; the condition of S J A^-1 J^T S 100, 55 and 47),
which the blend of the nodes of q5 follows poorly: from |q5| >= 20 to 30 deg Lambda's error
at k = 3 halves (26 % to 14 %), and beyond it hardly falls (13 % at 40, 14 % at 60 deg).
Moving the elbow's bound from -120 to -180 deg changes it by under 1 %, so the elbow's is
kept. Outside it the controller uses the exact EEDPs for that tick (and counts it as a
fallback).

**The approximated tick** (:func:`approximated_pose`, :func:`approximated_position`) needs
only Pinocchio's kinematics: it evaluates the EEDPs, assembles the flange's, moves them to the
tool point (:func:`tool_point`), forms the joint-space model they imply
(:func:`implied_joint_model`) and runs the exact tick's law on it, in one compiled call.
"""

from __future__ import annotations

import io
import lzma
import math
import operator
import os
import struct
import zipfile
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from cosmos._compiled import numba
from cosmos.control import _law
from cosmos.control._kinematics import point_acceleration_of_rates, point_jacobian
from cosmos.control._linalg import cholesky, eigh_into
from cosmos.control.eedp import ExactEEDP
from cosmos.errors import ArgumentError, CosmosError
from cosmos.robot import Robot

#: The pairs (a, b), a <= b, of joint rates in the quadratic form of mu.
PAIRS = [(a, b) for a in range(6) for b in range(a, 6)]
#: The entries (i, j), i <= j, of Lambda that are stored (the same pairs).
UPPER = PAIRS
N_LAMBDA, N_P, N_MU = len(UPPER), 6, 6 * len(PAIRS)
N_EEDP = N_LAMBDA + N_P + N_MU  # 153
N_PAIRS = len(PAIRS)  # 21 (a number the kernels can take as a constant; the list they cannot)
GROUPS = {"Lambda": slice(0, N_LAMBDA), "p": slice(N_LAMBDA, N_LAMBDA + N_P),
          "mu": slice(N_LAMBDA + N_P, N_EEDP)}

#: What a file may hold, checked before any array is read: values per table axis, nodes per
#: coordinate of (q4, q5), the polynomials' order, the bytes of all the arrays together (as
#: their headers declare them; the largest `cosmos eedp fit` writes, 16 levels, is 40 MB), the
#: members of the archive and the bytes of its directory and of an array's header.
MAX_LEVELS, MAX_NODES, MAX_ORDER = 64, 64, 16
MAX_BYTES = 128 * 1024 * 1024
MAX_MEMBERS, MAX_DIRECTORY, MAX_HEADER = 64, 64 * 1024, 10_000
#: The angles [rad] a domain or an axis may span, the lengths [m] and least span [m] of the
#: polynomials' normalisation of (r0, z0).
MAX_ANGLE, MAX_LENGTH, MIN_SPAN = 2.0 * math.pi, 10.0, 1e-3


@dataclass(frozen=True)
class Domain:
    """The part of configuration space the approximations cover [rad]."""

    q2: tuple[float, float] = (math.radians(-10.0), math.radians(90.0))
    q3: tuple[float, float] = (math.radians(-210.0), math.radians(-120.0))
    q4: tuple[float, float] = (math.radians(-90.0), math.radians(90.0))
    q5: tuple[float, float] = (math.radians(30.0), math.radians(95.0))  # and its negative

    def __post_init__(self) -> None:
        """Check each ``(lo, hi)``: finite angles, lo < hi, within +-2 pi; 0 < lo for |q5|."""
        for name in ("q2", "q3", "q4", "q5"):
            try:
                values = np.asarray(getattr(self, name), dtype=float)
            except (TypeError, ValueError):
                raise ArgumentError("bounds", f"(lo, hi) of {name} [rad]",
                                    repr(getattr(self, name))) from None
            pair = tuple(float(v) for v in values.reshape(-1))
            floor = 0.0 if name == "q5" else -MAX_ANGLE
            if (values.shape != (2,) or not all(math.isfinite(v) for v in pair)
                    or not floor <= pair[0] < pair[1] <= MAX_ANGLE):
                interval = "0 < lo < hi <= 2 pi" if name == "q5" else "-2 pi <= lo < hi <= 2 pi"
                raise ArgumentError("bounds", f"(lo, hi) of {name} [rad] with {interval}",
                                    _shown(values))
            if name == "q5" and pair[0] == 0.0:
                raise ArgumentError("bounds", "(lo, hi) of |q5| with 0 < lo (0 is the wrist "
                                    "singularity)", _shown(values))
            object.__setattr__(self, name, pair)

    def bounds(self) -> np.ndarray:
        """``[[lo, hi], ...]`` of q2, q3, q4 and |q5|."""
        return np.array([self.q2, self.q3, self.q4, self.q5])

    def sample(self, count: int, rng: np.random.Generator) -> np.ndarray:
        """``count`` configurations (count, 6), uniform in the domain, q1 = q6 = 0."""
        b = self.bounds()
        q = np.zeros((count, 6))
        q[:, 1:5] = rng.uniform(b[:, 0], b[:, 1], (count, 4))
        q[:, 4] *= rng.choice([-1.0, 1.0], count)
        return q

    def axis(self, index: int, levels: int) -> np.ndarray:
        """``levels`` values evenly over coordinate q2..q5 (``index`` 0..3).

        Those of q5 are split between its two bands.
        """
        lo, hi = self.bounds()[index]
        if index < 3:
            return np.linspace(lo, hi, levels) if levels > 1 else np.array([0.5 * (lo + hi)])
        half = max(levels // 2, 1)
        band = np.linspace(lo, hi, half) if half > 1 else np.array([0.5 * (lo + hi)])
        return np.concatenate([-band[::-1], band])


def pack(Lambda: np.ndarray, p: np.ndarray, C: np.ndarray) -> np.ndarray:
    """The EEDP vector (153,) of Lambda (6, 6), p (6,) and the C_ab (21, 6)."""
    return np.concatenate([[Lambda[i, j] for i, j in UPPER], p, C.reshape(-1)])


#: The cap [kg] on the effective inertia (scaled units) of the exact EEDPs that the
#: approximations are fitted to and measured against: the controller's own
#: (:data:`cosmos.control.controller.MAX_INERTIA`; a test holds them equal). Over the domain
#: the largest eigenvalue of the scaled Lambda is 250 kg (395 kg down to |q5| = 20 deg), 1/400
#: of it, so there the cap does not act and these are the uncapped EEDPs; it acts within
#: about 1.1 deg of the wrist singularity (q5 = 0) and 1.2 deg of the elbow's (q3 = -87.31 deg).
REFERENCE_MAX_INERTIA = 1e5


class CappedSamples(CosmosError):
    """Samples where the exact EEDPs are capped: a domain that reaches too near a singularity.

    Attributes:
        count: how many of the samples are capped.
    """

    def __init__(self, qs: np.ndarray, capped: np.ndarray) -> None:
        self.count = int(np.count_nonzero(capped))
        first = np.degrees(qs[int(np.argmax(capped))])
        super().__init__(
            f"{self.count} of the {len(qs)} samples are where the inertia cap "
            f"({REFERENCE_MAX_INERTIA:g} kg) acts, the first at q = "
            f"({', '.join(f'{v:.1f}' for v in first)}) deg: the domain reaches too near the "
            "wrist's (q5 = 0) or the elbow's singularity, where the EEDPs grow without bound; "
            "an approximation is fitted only where they are finite and smooth")


def reference(robot: Robot) -> ExactEEDP:
    """The exact EEDPs of ``robot``'s flange (a copy), with :data:`REFERENCE_MAX_INERTIA`."""
    flange = robot.copy()
    flange.set_tool((0.0, 0.0, 0.0))
    return ExactEEDP(flange, max_inertia=REFERENCE_MAX_INERTIA)


def exact_values(robot: Robot, qs: np.ndarray) -> np.ndarray:
    r"""The exact, uncapped EEDPs (N, 153) at the configurations ``qs`` (N, 6), for the flange.

    Each C_ab comes from mu at unit rates: :math:`C_{aa} = \mu(e_a)`,
    :math:`C_{ab} = \mu(e_a + e_b) - C_{aa} - C_{bb}`.

    Raises:
        CappedSamples: at some of ``qs`` the inertia cap acts (no value is returned).
    """
    eedp = reference(robot)
    out = np.empty((len(qs), N_EEDP))
    capped = np.zeros(len(qs), dtype=bool)
    unit = np.eye(6)
    for k, q in enumerate(qs):
        diagonal = np.empty((6, 6))
        for a in range(6):
            eedp.update(q, unit[a])
            diagonal[a] = eedp.mu
        C = np.empty((len(PAIRS), 6))
        for n, (a, b) in enumerate(PAIRS):
            if a == b:
                C[n] = diagonal[a]
            else:
                eedp.update(q, unit[a] + unit[b])
                C[n] = eedp.mu - diagonal[a] - diagonal[b]
        eedp.update(q, np.zeros(6))
        capped[k] = eedp.capped  # (a function of q alone)
        out[k] = pack(eedp.Lambda, eedp.p, C)
    if capped.any():
        raise CappedSamples(qs, capped)
    return out


def inertia_values(robot: Robot, qs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r"""Lambda's 21 elements and those of its inverse :math:`J A^{-1} J^T`, (N, 21) each.

    At the configurations ``qs`` (N, 6), for the flange; the elements (i, j), i <= j, of
    :data:`UPPER`. The inverse stays bounded at a singularity, where Lambda does not.

    Raises:
        CappedSamples: at some of ``qs`` the inertia cap acts.
    """
    eedp = reference(robot)
    Lam, inverse = np.empty((len(qs), N_LAMBDA)), np.empty((len(qs), N_LAMBDA))
    capped = np.zeros(len(qs), dtype=bool)
    rows, cols = np.array(UPPER).T
    zero = np.zeros(6)
    for k, q in enumerate(qs):
        eedp.update(q, zero)
        capped[k] = eedp.capped
        J = eedp.J
        Lam[k] = eedp.Lambda[rows, cols]
        inverse[k] = (J @ np.linalg.solve(eedp.A, J.T))[rows, cols]
    if capped.any():
        raise CappedSamples(qs, capped)
    return Lam, inverse


#: The frames at the shoulder (R1's origin) and at the wrist centre.
SHOULDER_FRAME, WRIST_FRAME = "link1", "link4"


def shoulder_to_wrist(d: np.ndarray, out: np.ndarray) -> np.ndarray:
    """``(r0, z0)`` [m] into ``out`` (2,), for ``d`` (3,) from the shoulder to the wrist centre.

    r0 is its length, z0 its vertical component.
    """
    out[0], out[1] = math.sqrt(d @ d), d[2]
    return out


def wrist_coordinates(robot: Robot, qs: np.ndarray) -> np.ndarray:
    """``(r0, z0)`` (N, 2) [m] of the wrist centre seen from the shoulder (R1's origin)."""
    model, data = robot.model, robot.model.createData()
    shoulder, wrist = model.getFrameId(SHOULDER_FRAME), model.getFrameId(WRIST_FRAME)
    out = np.empty((len(qs), 2))
    for k, q in enumerate(qs):
        pin.framesForwardKinematics(model, data, q)
        shoulder_to_wrist(data.oMf[wrist].translation - data.oMf[shoulder].translation, out[k])
    return out


#: The scale of the operational coordinates (a length for the angular ones, as for the cap on
#: the task inertia), so that errors of forces and of moments, of masses and of inertias add up.
SCALE = np.array([1.0, 1.0, 1.0, 0.1, 0.1, 0.1])

#: The weights of Lambda's elements (i, j) of :data:`UPPER` that make them masses [kg]
#: (:data:`SCALE`), and those of its inverse's, the inverse masses [1/kg].
LAMBDA_WEIGHTS = np.array([1.0 / (SCALE[i] * SCALE[j]) for i, j in UPPER])
INVERSE_WEIGHTS = 1.0 / LAMBDA_WEIGHTS
#: The weights of the 153 EEDPs (Lambda's, then those of the forces p and mu, 1 / SCALE).
EEDP_WEIGHTS = np.concatenate([LAMBDA_WEIGHTS, 1.0 / SCALE, np.tile(1.0 / SCALE, len(PAIRS))])


def relative_errors(approximate: np.ndarray, exact: np.ndarray) -> dict[str, tuple[float, float]]:
    r"""The global relative RMS error and the worst case of each group of EEDPs.

    For a group (Lambda, p, the Coriolis coefficients) of values ``v_s`` at samples ``s``,
    scaled to consistent units (:data:`SCALE`), the global relative error is
    :math:`\sqrt{\sum_s |a_s - v_s|^2 / \sum_s |v_s|^2}` and the worst case
    :math:`\max_s |a_s - v_s| / |v_s|`.

    Args:
        approximate: approximated EEDPs (N, 153).
        exact: the exact ones (N, 153).
    """
    a, x = approximate * EEDP_WEIGHTS, exact * EEDP_WEIGHTS
    return {group: relative_error(a[:, part], x[:, part])
            for group, part in [*GROUPS.items(), ("all", slice(0, N_EEDP))]}


def relative_error(approximate: np.ndarray, exact: np.ndarray) -> tuple[float, float]:
    r"""The global relative RMS error and the worst case of values (N, m) in consistent units.

    :math:`\sqrt{\sum_s |a_s - v_s|^2 / \sum_s |v_s|^2}` and :math:`\max_s |a_s - v_s| / |v_s|`.
    """
    d = approximate - exact
    per_sample = np.linalg.norm(d, axis=1) / np.maximum(np.linalg.norm(exact, axis=1), 1e-300)
    return float(np.sqrt((d**2).sum() / (exact**2).sum())), float(per_sample.max())


def monomials(order: int) -> list[tuple[int, int]]:
    """The exponents (i, j) of r0^i z0^j with i + j <= order: (order+1)(order+2)/2 of them."""
    return [(i, j) for i in range(order + 1) for j in range(order + 1 - i)]


def fit_nodes(robot: Robot, orders: Sequence[int], nodes: int, domain: Domain,
              values: Callable[[Robot, np.ndarray], np.ndarray], samples: int | None,
              rng: np.random.Generator
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[int, np.ndarray]]:
    r"""Least-squares polynomials in (r0, z0) of each order, at each node of (q4, q5).

    At each of the ``nodes`` x ``nodes`` nodes (:meth:`Domain.axis`), ``samples`` random
    (q2, q3) of the domain (the same for every order; default: four per coefficient of the
    highest order, at least 30), and for each order k the coefficients that minimise
    :math:`\sum_s |V_k(r_s, z_s) c - v_s|^2` over them, in the normalised coordinates of
    ``scale`` (the range of (r0, z0) over 2000 samples of the domain).

    Args:
        robot: the arm.
        orders: the orders k.
        nodes: nodes per coordinate of (q4, q5).
        domain: where.
        values: the exact values (N, m) at configurations (N, 6), e.g. :func:`exact_values`
            (which refuses a capped sample).
        samples: samples per node.
        rng: of the samples.

    Returns:
        The nodes of q4 and of q5 [rad], ``scale`` [m] and, per order, the coefficients
        (len(q4), len(q5), (k+1)(k+2)/2, m).
    """
    exponents = {k: monomials(k) for k in orders}
    samples = samples or max(30, 4 * max(len(e) for e in exponents.values()))
    q4, q5 = domain.axis(2, nodes), domain.axis(3, nodes)
    rz = wrist_coordinates(robot, domain.sample(2000, rng))
    scale = np.array([rz[:, 0].min(), rz[:, 0].max(), rz[:, 1].min(), rz[:, 1].max()])
    fits: dict[int, np.ndarray] = {}
    for i, a4 in enumerate(q4):
        for j, a5 in enumerate(q5):
            qs = domain.sample(samples, rng)
            qs[:, 3], qs[:, 4] = a4, a5
            rz = wrist_coordinates(robot, qs)
            exact = values(robot, qs)
            for k, e in exponents.items():
                if k not in fits:
                    fits[k] = np.empty((len(q4), len(q5), len(e), exact.shape[1]))
                fits[k][i, j] = np.linalg.lstsq(_vandermonde(rz, scale, e), exact, rcond=None)[0]
    return q4, q5, scale, fits


def evaluate_nodes(qs: np.ndarray, rz: np.ndarray, q4: np.ndarray, q5: np.ndarray,
                   coefficients: np.ndarray, scale: np.ndarray, order: int, blend: bool = True
                   ) -> np.ndarray:
    """The polynomials of :func:`fit_nodes` (any number m of values) at ``qs`` (N, 6), (N, m).

    ``rz`` (N, 2) are the configurations' wrist coordinates; the evaluation is the
    controller's (the four nodes around (q4, q5) blended, or the nearest one), in float32
    coefficients as a file stores them.
    """
    block = np.ascontiguousarray(coefficients, dtype=np.float32)
    exponents = np.array(monomials(order), dtype=np.int64)
    return np.array([_polynomial(q, r, q4, q5, block, scale, exponents, blend)
                     for q, r in zip(qs, rz, strict=True)])


# -- the sources ---------------------------------------------------------------------------

class Approximation:
    """An EEDP source that is not the exact computation: evaluate, save, load, describe.

    Attributes:
        kind: ``"table"`` or ``"poly"``.
        domain: the domain it was fitted on.
    """

    kind = ""

    def __init__(self, domain: Domain) -> None:
        self.domain = domain
        self._bounds = domain.bounds()

    def inside(self, q: np.ndarray) -> bool:
        """Whether ``q`` is in the fitted domain."""
        b = self._bounds
        return bool(b[0, 0] <= q[1] <= b[0, 1] and b[1, 0] <= q[2] <= b[1, 1]
                    and b[2, 0] <= q[3] <= b[2, 1] and b[3, 0] <= abs(q[4]) <= b[3, 1])

    def values(self, q: np.ndarray, r0z0: np.ndarray) -> np.ndarray:  # pragma: no cover
        """The approximated EEDPs (153,) at ``q`` with wrist coordinates ``r0z0`` (2,)."""
        raise NotImplementedError

    def runtime(self) -> np.ndarray:
        """The one array the approximated tick reads (:func:`approximated_pose`), made once.

        Its numbers (the kind, :data:`POLY` or :data:`TABLE`, the sizes, the domain, the
        nodes or the axes: float64, in its first float32 slots; the layout at :data:`POLY`),
        then the values as stored (float32).
        """
        made = self.__dict__.get("_runtime_array")
        if made is None:
            made = self._runtime_array = self._runtime_arrays()
        return made  # type: ignore[no-any-return]

    def _runtime_arrays(self) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    @property
    def stored(self) -> int:
        """How many numbers it stores."""
        raise NotImplementedError  # pragma: no cover

    def save(self, path: str | Path) -> None:
        """Write it to ``path`` exactly (NumPy's .npz; no suffix is added).

        Raises:
            CosmosError: the file cannot be written (the message says why).
        """
        arrays: dict[str, Any] = {"kind": np.array(self.kind), "bounds": self._bounds,
                                  **self._arrays()}
        file = Path(path)
        existed = file.exists()
        try:
            with file.open("wb") as out:  # (given a name, numpy would add .npz to it)
                np.savez_compressed(out, **arrays)
        except OSError as error:
            if not existed and file.is_file():
                file.unlink()  # not a truncated archive left behind
            raise CosmosError(f"cannot write '{path}': {error.strerror or error}") from None

    def _arrays(self) -> dict[str, np.ndarray]:  # pragma: no cover
        raise NotImplementedError


def _runtime(numbers: np.ndarray, *values: np.ndarray) -> np.ndarray:
    """``[len, *numbers]`` (float64) as float32 slots, then ``values`` (float32): one array."""
    head = np.concatenate([[numbers.size + 1.0], numbers]).astype(np.float64)
    return np.concatenate([head.view(np.float32), *(v.astype(np.float32) for v in values)])


class TableEEDP(Approximation):
    """The EEDPs stored on a grid over q* and looked up at the nearest grid point (section 9).

    Args:
        axes: the grid values of q2, q3, q4 and q5 [rad].
        table: the EEDPs at every grid point, (len(q2), len(q3), len(q4), len(q5), 153).
    """

    kind = "table"

    def __init__(self, axes: Sequence[npt.ArrayLike], table: npt.ArrayLike, domain: Domain
                 ) -> None:
        super().__init__(domain)
        if len(axes) != 4:
            raise ArgumentError("axes", "4 axes (q2, q3, q4, q5)", f"{len(axes)}")
        self.axes = [_axis(f"axis{i}", a, 1, MAX_LEVELS) for i, a in enumerate(axes)]
        shape = (*(a.size for a in self.axes), N_EEDP)
        self.table = _numbers("table", table, shape, np.float32,
                              "the lengths of axis0..axis3, then the 153 EEDPs")

    @classmethod
    def fit(cls, robot: Robot, levels: int, domain: Domain | None = None) -> TableEEDP:
        """Compute the table at ``levels`` values per coordinate."""
        domain = domain or Domain()
        axes = [domain.axis(i, levels) for i in range(4)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 4)
        qs = np.zeros((len(grid), 6))
        qs[:, 1:5] = grid
        table = exact_values(robot, qs).reshape(*(len(a) for a in axes), N_EEDP)
        return cls(axes, table, domain)

    @property
    def stored(self) -> int:
        """How many numbers the table holds."""
        return int(self.table.size)

    def values(self, q: np.ndarray, r0z0: np.ndarray) -> np.ndarray:
        """The EEDPs of the grid point nearest to ``q``."""
        a0, a1, a2, a3 = self.axes
        return _table_lookup(q, a0, a1, a2, a3, self.table)

    def _arrays(self) -> dict[str, np.ndarray]:
        return {"table": self.table, **{f"axis{i}": a for i, a in enumerate(self.axes)}}

    def _runtime_arrays(self) -> np.ndarray:
        head = [TABLE, 0.0, *(a.size for a in self.axes), *self._bounds.reshape(-1), 0, 0, 0, 0]
        return _runtime(np.concatenate([np.array(head, dtype=float), *self.axes]),
                        self.table.reshape(-1))


class PolynomialEEDP(Approximation):
    """Each EEDP a polynomial in (r0, z0), one per node of a grid over (q4, q5) (section 11).

    Args:
        order: the polynomials' total degree k.
        q4, q5: the grid's nodes [rad].
        coefficients: (len(q4), len(q5), (k+1)(k+2)/2, 153), for monomials in the normalised
            coordinates ``(2 (r0 - r_lo) / (r_hi - r_lo) - 1, ...)``.
        scale: ``[r_lo, r_hi, z_lo, z_hi]`` [m], the normalisation.
        domain: where it was fitted.
        blend: blend the four nodes around (q4, q5) bilinearly (else take the nearest node:
            the paper's scheme, with its arithmetic; far less accurate here, see the report).
    """

    kind = "poly"

    def __init__(self, order: int, q4: np.ndarray, q5: np.ndarray, coefficients: np.ndarray,
                 scale: np.ndarray, domain: Domain, blend: bool = True,
                 gravity: np.ndarray | None = None, gravity_order: int | None = None) -> None:
        super().__init__(domain)
        self.blend = bool(blend)
        self.order = _order("order", order)
        self.q4 = _axis("q4", q4, 2, MAX_NODES)
        self.q5 = _axis("q5", q5, 2, MAX_NODES)
        self.exponents = np.array(monomials(self.order), dtype=np.int64)
        nodes = (self.q4.size, self.q5.size)
        self.coefficients = _numbers(
            "coefficients", coefficients, (*nodes, len(self.exponents), N_EEDP), np.float32,
            "the nodes of q4 and q5, the (k+1)(k+2)/2 monomials of order k, the 153 EEDPs")
        self.scale = _numbers("scale", scale, (4,), float, "r_lo, r_hi, z_lo, z_hi [m]")
        spans = self.scale[1] - self.scale[0], self.scale[3] - self.scale[2]
        if np.any(np.abs(self.scale) > MAX_LENGTH) or min(spans) < MIN_SPAN:
            raise ArgumentError("scale", f"r_lo < r_hi and z_lo < z_hi [m], at least "
                                f"{MIN_SPAN * 1e3:g} mm apart, within +-{MAX_LENGTH:g} m",
                                _shown(self.scale))
        if gravity is None:
            self.gravity_order, self.gravity = self.order, None
        else:
            if gravity_order is None:
                raise ArgumentError("gravity_order", "the order of the gravity polynomials",
                                    "None beside a gravity block")
            self.gravity_order = _order("gravity_order", gravity_order)
            self.gravity = _numbers(
                "gravity", gravity, (*nodes, len(monomials(self.gravity_order)), N_P),
                np.float32, "the nodes of q4 and q5, the monomials of gravity_order, the 6 "
                "gravity EEDPs")
        self._gravity_exponents = np.array(monomials(self.gravity_order), dtype=np.int64)

    @classmethod
    def fit(cls, robot: Robot, order: int, nodes: int, domain: Domain | None = None,
            samples: int | None = None, seed: int = 0,
            gravity_order: int | None = None) -> PolynomialEEDP:
        """Least-squares fits at ``nodes`` x ``nodes`` nodes of (q4, q5).

        Args:
            robot: the arm (its flange is used).
            order: k.
            nodes: nodes per coordinate of (q4, q5).
            domain: the domain.
            samples: samples of (q2, q3) per node (default: four per coefficient of the
                higher order, at least 30).
            seed: of the samples.
            gravity_order: a higher order for the 6 gravity EEDPs p (None: k). Their error
                is what leaves a static error (a force error dp held by the stiffness), so
                it pays to fit them more closely than the others.
        """
        domain = domain or Domain()
        g_order = order if gravity_order is None else _order("gravity_order", gravity_order)
        q4, q5, scale, fits = fit_nodes(robot, sorted({order, g_order}), nodes, domain,
                                        exact_values, samples, np.random.default_rng(seed))
        coefficients = fits[order]
        if g_order == order:
            return cls(order, q4, q5, coefficients, scale, domain)
        coefficients[:, :, :, GROUPS["p"]] = 0.0  # (not used: the gravity block is)
        return cls(order, q4, q5, coefficients, scale, domain,
                   gravity=fits[g_order][..., GROUPS["p"]], gravity_order=g_order)

    @property
    def stored(self) -> int:
        """How many numbers the coefficients are (those the evaluation uses)."""
        if self.gravity is None:
            return int(self.coefficients.size)
        unused = self.coefficients.size // N_EEDP * N_P  # p's columns of the main block
        return int(self.coefficients.size - unused + self.gravity.size)

    def values(self, q: np.ndarray, r0z0: np.ndarray) -> np.ndarray:
        """The polynomials at (r0, z0), of the nodes around (q4, q5).

        Those of the four nodes around it blended bilinearly (``blend``), or the nearest
        node's (the paper's arithmetic).
        """
        out = _polynomial(q, r0z0, self.q4, self.q5, self.coefficients, self.scale,
                          self.exponents, self.blend)
        if self.gravity is not None:
            out[N_LAMBDA:N_LAMBDA + N_P] = _polynomial(
                q, r0z0, self.q4, self.q5, self.gravity, self.scale, self._gravity_exponents,
                self.blend)
        return out

    def _runtime_arrays(self) -> np.ndarray:
        head = [POLY, float(self.blend), self.q4.size, self.q5.size, self.order,
                self.gravity_order, *self._bounds.reshape(-1), *self.scale]
        gravity = (self.gravity if self.gravity is not None
                   else self.coefficients[:, :, :, GROUPS["p"]])
        return _runtime(np.concatenate([np.array(head, dtype=float), self.q4, self.q5]),
                        self.coefficients.reshape(-1), gravity.reshape(-1))

    def _arrays(self) -> dict[str, np.ndarray]:
        arrays = {"order": np.array(self.order), "q4": self.q4, "q5": self.q5,
                  "coefficients": self.coefficients, "scale": self.scale,
                  "blend": np.array(self.blend)}
        if self.gravity is not None:
            arrays.update(gravity=self.gravity, gravity_order=np.array(self.gravity_order))
        return arrays


# -- the file --------------------------------------------------------------------------------

#: Each array of a file: its dimensions and the kinds of numpy type it may have (f float,
#: i u integer, b bool, U text).
_MEMBERS: dict[str, tuple[int, str]] = {
    "kind": (0, "U"), "bounds": (2, "fiu"),
    **{f"axis{i}": (1, "fiu") for i in range(4)}, "table": (5, "f"),
    "order": (0, "iu"), "gravity_order": (0, "iu"), "q4": (1, "fiu"), "q5": (1, "fiu"),
    "coefficients": (4, "f"), "gravity": (4, "f"), "scale": (1, "fiu"), "blend": (0, "biu"),
}
#: The errors of reading a damaged archive (zipfile's, zlib's, lzma's and numpy's own).
_UNREADABLE = (OSError, EOFError, ValueError, RuntimeError, NotImplementedError, OverflowError,
               struct.error, zipfile.BadZipFile, zlib.error, lzma.LZMAError)


class _Refused(Exception):
    """A file that is an archive, but not one of an approximation (the message says why)."""


class _Archive:
    """The arrays of a NumPy ``.npz`` (a zip archive of ``.npy`` files), read with bounded work.

    Before the zip module reads the archive's directory, the end record's count of members and
    size of the directory are checked (:data:`MAX_MEMBERS`, :data:`MAX_DIRECTORY`); an array's
    header is read from at most :data:`MAX_HEADER` bytes of its member, and its declared size
    is checked against what is left of :data:`MAX_BYTES` before the array is allocated.
    Python objects (pickles) are never loaded.
    """

    def __init__(self, path: Path) -> None:
        self._file = path.open("rb")
        try:
            self._check_directory()
            self._zip = zipfile.ZipFile(self._file)
        except BaseException:
            self._file.close()
            raise
        self._budget = MAX_BYTES

    def __enter__(self) -> _Archive:
        return self

    def __exit__(self, *exc: object) -> None:
        self._zip.close()
        self._file.close()

    def _check_directory(self) -> None:
        """Refuse an archive whose directory is larger than an approximation's would be."""
        size = os.fstat(self._file.fileno()).st_size
        end = struct.Struct("<4s4H2LH")  # the zip's end record: 22 bytes, then its comment
        tail_size = min(size, end.size + 0xFFFF + 20)  # room for a zip64 locator before it
        self._file.seek(size - tail_size)
        tail = self._file.read(tail_size)
        at = len(tail) - end.size  # where the zip module looks first, then backwards
        if at < 0 or tail[at:at + 4] != b"PK\x05\x06" or tail[-2:] != b"\0\0":
            at = tail.rfind(b"PK\x05\x06", 0, max(len(tail) - end.size + 1, 0))
        if at < 0:
            raise zipfile.BadZipFile("no end of central directory")
        fields = end.unpack_from(tail, at)
        members, directory = fields[4], fields[5]
        if tail[max(at - 20, 0):at].startswith(b"PK\x06\x07") or members == 0xFFFF:
            raise _Refused("it is a ZIP64 archive, which `cosmos eedp fit` does not write")
        if members > MAX_MEMBERS or directory > MAX_DIRECTORY:
            raise _Refused(f"it is an archive of {members} members ({directory} bytes of "
                           f"directory); an approximation's has at most {MAX_MEMBERS}")

    def __contains__(self, key: str) -> bool:
        return f"{key}.npy" in self._zip.NameToInfo

    def array(self, key: str) -> np.ndarray:
        """The array ``key``, after checking its header against :data:`_MEMBERS` and the budget.

        Raises:
            KeyError: it is not in the archive.
            _Refused: its header declares another type, another number of dimensions, or
                more bytes than are left of :data:`MAX_BYTES`.
        """
        name = f"{key}.npy"
        if name not in self._zip.NameToInfo:
            raise KeyError(key)
        with self._zip.open(name) as member:
            header = io.BytesIO(member.read(MAX_HEADER + 12))
        version = np.lib.format.read_magic(header)
        if version == (1, 0):
            shape, _, dtype = np.lib.format.read_array_header_1_0(header, MAX_HEADER)
        elif version == (2, 0):
            shape, _, dtype = np.lib.format.read_array_header_2_0(header, MAX_HEADER)
        else:
            raise _Refused(f"its '{key}' is a .npy file of version {version[0]}.{version[1]}, "
                           "which `cosmos eedp fit` does not write")
        ndim, kinds = _MEMBERS[key]
        if dtype.hasobject:
            raise _Refused(f"its '{key}' holds Python objects (a pickle), which are not loaded")
        if dtype.kind not in kinds or dtype.fields is not None or dtype.subdtype is not None:
            expected = {"U": "text", "f": "floating-point numbers", "iu": "whole numbers",
                        "biu": "True or False"}.get(kinds, "numbers")
            raise _Refused(f"its '{key}' is of type {dtype}, expected {expected}")
        if len(shape) != ndim or min(shape, default=0) < 0:
            raise _Refused(f"its '{key}' has shape {shape}, expected {ndim} dimensions")
        size = math.prod(shape) * dtype.itemsize  # [bytes]
        if size > self._budget:
            raise _Refused(f"its '{key}' declares {size:,} bytes (shape {shape} of {dtype}), "
                           f"more than an approximation may hold ({MAX_BYTES:,} bytes in all)")
        self._budget -= size
        with self._zip.open(name) as member:
            return np.lib.format.read_array(member, allow_pickle=False,
                                            max_header_size=MAX_HEADER)

    def scalar(self, key: str) -> Any:
        """A 0-d array's value, as a Python object."""
        return self.array(key).item()


def load(path: str | Path) -> Approximation:
    """Read an approximation written by :meth:`Approximation.save`, validated.

    The file is checked before anything is computed from it: it must be a NumPy ``.npz``
    archive (no pickled objects) holding the arrays of its kind with the types and dimensions
    they have when :meth:`Approximation.save` writes them, within the sizes of
    :data:`MAX_LEVELS`, :data:`MAX_NODES`, :data:`MAX_ORDER` and :data:`MAX_BYTES` (checked
    from the arrays' headers, before they are read); then the constructors check the shapes
    against each other (a table against its axes, the coefficients against the order and the
    nodes), that every value is finite, the axes increasing and the domain and the
    normalisation sound.

    Raises:
        CosmosError: the file is missing, is not an approximation, or is not a sound one;
            the message names the array and what is wrong with it.
    """
    file = Path(path)

    def refused(reason: str) -> CosmosError:
        return CosmosError(f"cannot read the EEDP approximation '{path}': {reason}")

    if not file.exists():
        raise refused("no such file")
    if not file.is_file():
        raise refused("it is a folder" if file.is_dir() else "it is not a regular file")
    try:
        with _Archive(file) as archive:
            return _from_archive(archive)
    except _Refused as error:
        raise refused(str(error)) from None
    except ArgumentError as error:
        raise refused(f"its '{error.argument}': expected {error.expected}, got {error.got}"
                      ) from None
    except KeyError as error:
        raise refused(f"it is not a file written by `cosmos eedp fit` (no '{error.args[0]}' "
                      "in it)") from None
    except (RecursionError, MemoryError, *_UNREADABLE):
        raise refused("it is not a file written by `cosmos eedp fit` (not a NumPy archive)"
                      ) from None


def _from_archive(archive: _Archive) -> Approximation:
    """The approximation in an open archive (see :func:`load`)."""
    kind = str(archive.scalar("kind"))
    if kind not in ("table", "poly"):
        raise _Refused(f"it holds an approximation of unknown kind '{kind[:20]}' (there are "
                       "table and poly)")
    bounds = archive.array("bounds")
    if bounds.shape != (4, 2):
        raise ArgumentError("bounds", "shape (4, 2): (lo, hi) of q2, q3, q4 and |q5| [rad]",
                            f"{bounds.shape}")
    domain = Domain(*bounds)
    if kind == "table":
        return TableEEDP([archive.array(f"axis{i}") for i in range(4)], archive.array("table"),
                         domain)
    order = archive.scalar("order")
    if not MAX_ORDER >= order >= 0:  # (before the coefficients' size depends on it)
        raise ArgumentError("order", f"0 to {MAX_ORDER}", f"{order}")
    blend = archive.scalar("blend")
    if blend not in (0, 1):
        raise ArgumentError("blend", "True or False", f"{blend!r}")
    gravity, gravity_order = None, None
    if "gravity" in archive or "gravity_order" in archive:
        gravity_order = archive.scalar("gravity_order")
        if not MAX_ORDER >= gravity_order >= 0:
            raise ArgumentError("gravity_order", f"0 to {MAX_ORDER}", f"{gravity_order}")
        gravity = archive.array("gravity")
    return PolynomialEEDP(order, archive.array("q4"), archive.array("q5"),
                          archive.array("coefficients"), archive.array("scale"), domain,
                          bool(blend), gravity, gravity_order)


def _shown(values: npt.ArrayLike) -> str:
    """A short text of ``values`` for a message."""
    text = np.array2string(np.asarray(values), precision=4, threshold=8, separator=", ")
    return text if len(text) <= 80 else text[:77] + "..."


def _numbers(name: str, values: npt.ArrayLike, shape: tuple[int, ...], dtype: Any,
             what: str) -> np.ndarray:
    """``values`` as a C-contiguous array of ``dtype``, its shape and finiteness checked.

    A float32 array is checked after the conversion (a float64 beyond its range is not finite).
    """
    try:
        with np.errstate(over="ignore", invalid="ignore"):
            array = np.ascontiguousarray(values, dtype=dtype)
    except (TypeError, ValueError):
        raise ArgumentError(name, f"numbers ({what})", "values that are not numbers") from None
    if array.shape != shape:
        raise ArgumentError(name, f"shape {shape} ({what})", f"{array.shape}")
    finite = np.isfinite(array)
    if not finite.all():
        where = "within float32's range" if array.dtype == np.float32 else "finite"
        raise ArgumentError(name, f"finite numbers ({where})",
                            f"{array.size - int(np.count_nonzero(finite))} that are not")
    return array


def _axis(name: str, values: npt.ArrayLike, least: int, most: int) -> np.ndarray:
    """An axis of angles [rad]: ``least`` to ``most`` finite values, increasing, within +-2 pi."""
    try:
        axis = np.asarray(values)
    except ValueError:  # (a ragged list)
        raise ArgumentError(name, "an axis of numbers", "a ragged sequence") from None
    if axis.ndim != 1 or not least <= axis.size <= most:
        got = f"{axis.size}" if axis.ndim == 1 else f"shape {axis.shape}"
        raise ArgumentError(name, f"{least} to {most} values (an axis)", got)
    axis = _numbers(name, axis, axis.shape, float, "an axis")
    if np.any(np.diff(axis) <= 0.0) or np.any(np.abs(axis) > MAX_ANGLE):
        raise ArgumentError(name, "angles [rad] in increasing order, within +-2 pi",
                            _shown(axis))
    return axis


def _order(name: str, value: object) -> int:
    """A polynomial order: a whole number from 0 to :data:`MAX_ORDER`."""
    try:
        order = operator.index(value)  # type: ignore[arg-type]
    except TypeError:
        raise ArgumentError(name, f"a whole number 0 to {MAX_ORDER}", repr(value)) from None
    if not 0 <= order <= MAX_ORDER:
        raise ArgumentError(name, f"0 to {MAX_ORDER}", f"{order}")
    return order


def _vandermonde(rz: np.ndarray, scale: np.ndarray, exponents: list[tuple[int, int]]
                 ) -> np.ndarray:
    r = 2.0 * (rz[:, 0] - scale[0]) / (scale[1] - scale[0]) - 1.0
    z = 2.0 * (rz[:, 1] - scale[2]) / (scale[3] - scale[2]) - 1.0
    return np.column_stack([r**i * z**j for i, j in exponents])


# -- compiled evaluation ---------------------------------------------------------------------

@numba.njit(cache=True, nogil=True)
def _nearest(axis, value):
    """Index of the value of a sorted ``axis`` nearest to ``value``."""
    k = np.searchsorted(axis, value)
    if k <= 0:
        return 0
    if k >= axis.size:
        return axis.size - 1
    return k if axis[k] - value < value - axis[k - 1] else k - 1


@numba.njit(cache=True, nogil=True)
def _table_lookup(q, a0, a1, a2, a3, table):
    i, j = _nearest(a0, q[1]), _nearest(a1, q[2])
    k, m = _nearest(a2, q[3]), _nearest(a3, q[4])
    return table[i, j, k, m].astype(np.float64)


@numba.njit(cache=True, nogil=True)
def _bracket(axis, value):
    """``(k, w)``: value lies between axis[k] and axis[k + 1], at the fraction w (clamped)."""
    k = np.searchsorted(axis, value) - 1
    k = min(max(k, 0), axis.size - 2)
    w = (value - axis[k]) / (axis[k + 1] - axis[k])
    return k, min(max(w, 0.0), 1.0)


@numba.njit(cache=True, nogil=True)
def _polynomial(q, r0z0, q4, q5, coefficients, scale, exponents, blend):
    r = 2.0 * (r0z0[0] - scale[0]) / (scale[1] - scale[0]) - 1.0
    z = 2.0 * (r0z0[1] - scale[2]) / (scale[3] - scale[2]) - 1.0
    terms = exponents.shape[0]
    basis = np.empty(terms)
    for t in range(terms):  # the monomials, shared by every EEDP
        basis[t] = r ** exponents[t, 0] * z ** exponents[t, 1]
    if not blend:
        block = coefficients[_nearest(q4, q[3]), _nearest(q5, q[4])]
        out = np.zeros(block.shape[1])
        for t in range(terms):
            b = basis[t]
            for e in range(block.shape[1]):
                out[e] += b * block[t, e]
        return out
    # The four nodes of (q4, q5) around q, their polynomials blended bilinearly (q5's two
    # bands are apart: across the wrist singularity the nearer band's edge is used).
    i, u = _bracket(q4, q[3])
    j, v = _bracket(q5, q[4])
    if q5[j] < 0.0 < q5[j + 1]:
        j, v = (j, 1.0) if q[4] < 0.0 else (j + 1, 0.0)
        if j + 1 >= q5.size:
            j, v = j - 1, 1.0
    out = np.zeros(coefficients.shape[3])
    for a, b, weight in ((i, j, (1 - u) * (1 - v)), (i + 1, j, u * (1 - v)),
                         (i, j + 1, (1 - u) * v), (i + 1, j + 1, u * v)):
        if weight == 0.0:
            continue
        block = coefficients[a, b]
        for t in range(terms):
            c = weight * basis[t]
            for e in range(block.shape[1]):
                out[e] += c * block[t, e]
    return out


#: The least effective inertia [kg] (in the scaled coordinates of the task's inertia cap) that
#: an approximated Lambda keeps: fitted elements can make it indefinite, and a direction of
#: negative or vanishing inertia would turn the control of that direction around.
MIN_INERTIA = 1.0


@numba.njit(cache=True, nogil=True)
def assemble(values, q, dq, Lam, mu, p):
    """Lambda, mu, p in the base frame from the EEDPs (153,) at (0, q*): the rotation by q1.

    The approximated Lambda is kept positive definite: its eigenvalues, in the scaled
    coordinates (:data:`SCALE`), are kept at :data:`MIN_INERTIA` at least
    (:func:`_assemble_into`, which the approximated tick runs on its own buffer).
    """
    _assemble_into(values, values[N_LAMBDA:N_LAMBDA + N_P], q, dq, Lam, mu, p, np.empty(6),
                   np.empty((6, 6)), np.empty((6, 6)), np.empty((6, 6)), np.empty((6, 6)))


@numba.njit(cache=True, nogil=True, inline="always")
def _assemble_into(values, p0, q, dq, Lam, mu, p, mu0, L0, shifted, a, V):
    r"""Lambda, mu, p (base frame) from the EEDPs ``values`` (153,) and p* ``p0`` (6,).

    :math:`\mu^* = \sum_{a \le b} C_{ab} \dot q_a \dot q_b`; :math:`\Lambda^*` floored to
    :data:`MIN_INERTIA` in scaled coordinates (a Cholesky factorisation of it less the floor
    proves it above, cheaply; else its eigenvalues are floored); then the rotation by q1,
    :math:`R = \operatorname{diag}(R_z(q_1), R_z(q_1))`: :math:`\Lambda = R \Lambda^* R^T`,
    :math:`\mu = R \mu^*`, :math:`p = R p^*`. ``mu0``, ``L0``, ``shifted``, ``a``, ``V``:
    scratch (6,), (6, 6) x 4.
    """
    n = 0
    for i in range(6):
        mu0[i] = 0.0
        for j in range(i, 6):
            L0[i, j] = values[n]
            L0[j, i] = values[n]
            n += 1
    n = N_LAMBDA + N_P
    for a_ in range(6):
        for b in range(a_, 6):
            w = dq[a_] * dq[b]
            for r in range(6):
                mu0[r] += values[n + r] * w
            n += 6
    for i in range(6):
        for j in range(6):
            L0[i, j] /= SCALE[i] * SCALE[j]
            shifted[i, j] = L0[i, j] - (MIN_INERTIA if i == j else 0.0)
    if not cholesky(shifted, 6, a):
        eigh_into(L0, 6, a, V)
        for i in range(6):
            for j in range(6):
                acc = 0.0
                for k in range(6):
                    acc += V[i, k] * max(a[k, k], MIN_INERTIA) * V[j, k]
                shifted[i, j] = acc
        for i in range(6):
            for j in range(6):
                L0[i, j] = shifted[i, j]
    for i in range(6):
        for j in range(6):
            L0[i, j] *= SCALE[i] * SCALE[j]
    c, s = math.cos(q[0]), math.sin(q[0])
    for o in (0, 3):  # R = diag(Rz, Rz): the rows, then the columns, in triples (x, y, z)
        for j in range(6):  # R L0 into shifted
            shifted[o, j] = c * L0[o, j] - s * L0[o + 1, j]
            shifted[o + 1, j] = s * L0[o, j] + c * L0[o + 1, j]
            shifted[o + 2, j] = L0[o + 2, j]
        mu[o], mu[o + 1], mu[o + 2] = (c * mu0[o] - s * mu0[o + 1], s * mu0[o] + c * mu0[o + 1],
                                       mu0[o + 2])
        p[o], p[o + 1], p[o + 2] = c * p0[o] - s * p0[o + 1], s * p0[o] + c * p0[o + 1], p0[o + 2]
    for o in (0, 3):
        for i in range(6):  # (R L0) R^T
            Lam[i, o] = c * shifted[i, o] - s * shifted[i, o + 1]
            Lam[i, o + 1] = s * shifted[i, o] + c * shifted[i, o + 1]
            Lam[i, o + 2] = shifted[i, o + 2]


@numba.njit(cache=True, nogil=True, inline="always")
def _wrench_to_tool(rho, v, o):
    r"""Six numbers at ``v[o:o+6]`` as a wrench moved from the flange to the tool point.

    :math:`T^{-T} (f, n) = (f,\ n - \rho \times f)`, in place.
    """
    fx, fy, fz = v[o], v[o + 1], v[o + 2]
    v[o + 3] -= rho[1] * fz - rho[2] * fy
    v[o + 4] -= rho[2] * fx - rho[0] * fz
    v[o + 5] -= rho[0] * fy - rho[1] * fx


@numba.njit(cache=True, nogil=True, inline="always")
def tool_point(Lam, mu, p, rho, omega, X):
    r"""The flange's EEDPs (in place) made the tool point's, ``rho`` [m] from the flange.

    The tool point is carried by the flange, :math:`x_t = x_f + \rho` with
    :math:`\rho = R\,r` (``r`` the tool offset in the flange frame, ``R`` its rotation), so
    its twist is :math:`\dot x_t = T \dot x_f`,
    :math:`T = \begin{pmatrix} I & -[\rho]_\times \\ 0 & I \end{pmatrix}`, and
    :math:`J_t = T J_f`. Then, from eqs. (20), (46), (25), (26) (any A, any J):

    .. math::
        \Lambda_t = (T \Lambda_f^{-1} T^T)^{-1} = T^{-T} \Lambda_f T^{-1}, \qquad
        \bar J_t = \bar J_f T^{-1}, \qquad p_t = \bar J_t^T g = T^{-T} p_f, \\
        h_t = \dot J_t \dot q = T h_f + \dot T \dot x_f, \qquad
        \mu_t = \bar J_t^T b - \Lambda_t h_t = T^{-T} (\mu_f - \Lambda_f\, c), \quad
        c = T^{-1} \dot T \dot x_f = (\omega \times (\omega \times \rho),\ 0)

    with :math:`T^{-T} (f, n) = (f, n - \rho \times f)` (a wrench moved to the tool point)
    and :math:`\omega` the flange's angular velocity [rad/s]: :math:`c` is the tool point's
    centripetal acceleration about the flange.

    Args:
        Lam: the flange's Lambda (6, 6), base frame; overwritten with the tool point's.
        mu: the flange's mu (6,); overwritten.
        p: the flange's p (6,); overwritten.
        rho: the tool point from the flange, base frame (3,) [m].
        omega: the angular velocity (3,) [rad/s].
        X: scratch (6, 6).
    """
    wx, wy, wz = omega[0], omega[1], omega[2]
    ux = wy * rho[2] - wz * rho[1]  # omega x rho
    uy = wz * rho[0] - wx * rho[2]
    uz = wx * rho[1] - wy * rho[0]
    cx, cy, cz = wy * uz - wz * uy, wz * ux - wx * uz, wx * uy - wy * ux  # omega x (omega x rho)
    for i in range(6):
        mu[i] -= Lam[i, 0] * cx + Lam[i, 1] * cy + Lam[i, 2] * cz
    _wrench_to_tool(rho, mu, 0)
    _wrench_to_tool(rho, p, 0)
    for j in range(6):  # row j of X: column j of T^-T Lambda, so X = Lambda T^-1
        for i in range(6):
            X[j, i] = Lam[i, j]
        _wrench_to_tool(rho, X[j], 0)
    for i in range(6):  # Lambda_t = T^-T (Lambda T^-1), column by column
        for k in range(6):
            Lam[k, i] = X[k, i]
        _column_to_tool(rho, Lam, i)


@numba.njit(cache=True, nogil=True, inline="always")
def _column_to_tool(rho, M, j):
    """Column ``j`` of ``M`` (6, 6) as a wrench moved to the tool point (as _wrench_to_tool)."""
    fx, fy, fz = M[0, j], M[1, j], M[2, j]
    M[3, j] -= rho[1] * fz - rho[2] * fy
    M[4, j] -= rho[2] * fx - rho[0] * fz
    M[5, j] -= rho[0] * fy - rho[1] * fx


@numba.njit(cache=True, nogil=True, inline="always")
def implied_joint_model(Lam, mu, p, J, h, A, b_minus_g, g_hold, X, n):
    r"""The joint-space model the EEDPs imply, for a square non-singular J (eqs. 20, 25, 26).

    With :math:`\bar J = J^{-1}`, eqs. (20), (25) and (26) invert to

    .. math:: A = J^T \Lambda J, \qquad b - g = J^T (\mu + \Lambda h - p), \qquad
              -g = -J^T p

    (exactly the arm's where the EEDPs are exact and uncapped). The approximated tick keeps
    the law's joint-space parts (the joint limits' potential, the rate and torque limits, a
    position task's null space) on this model, so that they need no computeAllTerms.

    Args:
        Lam: the tool point's Lambda (6, 6).
        mu: its mu (6,).
        p: its p (6,).
        J: its basic Jacobian (6, n).
        h: its :math:`\dot J \dot q` (6,).
        A: output (n, n) (Pinocchio's data.M, which the controller's other parts read).
        b_minus_g: output (n,) (data.nle).
        g_hold: output (n,), :math:`-g` (data.g).
        X: scratch (6, n).
        n: the number of joints.
    """
    for i in range(6):
        for k in range(n):
            s = 0.0
            for j in range(6):
                s += Lam[i, j] * J[j, k]
            X[i, k] = s
    for i in range(n):
        for k in range(i, n):
            s = 0.0
            for j in range(6):
                s += J[j, i] * X[j, k]
            A[i, k] = s
            A[k, i] = s
    for k in range(n):
        sb = 0.0
        sg = 0.0
        for j in range(6):
            sb += J[j, k] * (mu[j] - p[j])
            sb += X[j, k] * h[j]  # (Lambda J)^T h = J^T Lambda h
            sg -= J[j, k] * p[j]
        b_minus_g[k] = sb
        g_hold[k] = sg


# -- the approximated tick: one compiled call after Pinocchio's kinematics ----------------------

#: The kinds of a source's runtime array (:meth:`Approximation.runtime`). Its first
#: 2 x ``numbers`` float32 slots hold float64 numbers: ``[numbers, kind, blend, n4 | s0,
#: n5 | s1, order | s2, gravity order | s3, bounds (8: lo, hi of q2, q3, q4, |q5|), scale (4),
#: then the nodes of q4 and q5, or the axes]``; then the values as stored (float32): the
#: coefficients and the gravity block, or the table.
POLY, TABLE = 1.0, 2.0
_HEAD = 19


@numba.njit(cache=True, nogil=True, inline="always")
def _inside(small, q):
    """Whether ``q`` is in the domain of a source's runtime numbers (as :meth:`inside`)."""
    return (small[7] <= q[1] <= small[8] and small[9] <= q[2] <= small[10]
            and small[11] <= q[3] <= small[12] and small[13] <= abs(q[4]) <= small[14])


@numba.njit(cache=True, nogil=True, inline="always")
def _around(q4, q5, q, blend):
    """``(i, j, u, v)``: the nodes (i, j) to (i + 1, j + 1) around (q4, q5) and the fractions.

    As :func:`_polynomial`: blended, the four nodes around weighted bilinearly (q5's two bands
    kept apart); else the nearest node, at ``u = v = 0``.
    """
    if not blend:
        return _nearest(q4, q[3]), _nearest(q5, q[4]), 0.0, 0.0
    i, u = _bracket(q4, q[3])
    j, v = _bracket(q5, q[4])
    if q5[j] < 0.0 < q5[j + 1]:
        j, v = (j, 1.0) if q[4] < 0.0 else (j + 1, 0.0)
        if j + 1 >= q5.size:
            j, v = j - 1, 1.0
    return i, j, u, v


@numba.njit(cache=True, nogil=True, inline="always")
def _poly_into(q, r0, z0, small, big, values, p0):
    """The polynomials of a source's runtime array at (r0, z0), into ``values`` and ``p0``.

    The sums of :func:`_polynomial` (the monomials r^i z^j in the order of
    :func:`monomials`), over the 153 EEDPs of the main block (contiguous sums, two terms at
    a time, which the compiler vectorises), and p* from the gravity block into ``p0``.
    """
    blend = small[2] != 0.0
    n4, n5, order, g_order = int(small[3]), int(small[4]), int(small[5]), int(small[6])
    q4 = small[_HEAD:_HEAD + n4]
    q5 = small[_HEAD + n4:_HEAD + n4 + n5]
    r = 2.0 * (r0 - small[15]) / (small[16] - small[15]) - 1.0
    z = 2.0 * (z0 - small[17]) / (small[18] - small[17]) - 1.0
    terms = (order + 1) * (order + 2) // 2
    g_terms = (g_order + 1) * (g_order + 2) // 2
    start = 2 * small.size  # the coefficients, then the gravity block
    gravity = start + n4 * n5 * terms * N_EEDP
    for e in range(N_EEDP):
        values[e] = 0.0
    for e in range(N_P):
        p0[e] = 0.0
    i0, j0, u, v = _around(q4, q5, q, blend)
    for corner in range(4):
        a, b = i0 + corner % 2, j0 + corner // 2
        weight = (u if corner % 2 else 1.0 - u) * (v if corner // 2 else 1.0 - v)
        if weight == 0.0:
            continue
        row = start + (a * n5 + b) * terms * N_EEDP
        ri = 1.0
        for i in range(order + 1):
            c = weight * ri
            left = order + 1 - i  # the terms r^i z^j, j = 0 .. order - i: two at a time
            while left > 1:
                block, after, cz = big[row:row + N_EEDP], big[row + N_EEDP:row + 2 * N_EEDP], c * z
                for e in range(N_EEDP):
                    values[e] += c * block[e] + cz * after[e]
                row += 2 * N_EEDP
                c = cz * z
                left -= 2
            if left:
                block = big[row:row + N_EEDP]
                for e in range(N_EEDP):
                    values[e] += c * block[e]
                row += N_EEDP
            ri *= r
        row = gravity + (a * n5 + b) * g_terms * N_P
        ri = 1.0
        for i in range(g_order + 1):
            c = weight * ri
            for _ in range(g_order + 1 - i):
                for e in range(N_P):
                    p0[e] += c * big[row + e]
                row += N_P
                c *= z
            ri *= r


@numba.njit(cache=True, nogil=True, inline="always")
def _table_into(q, small, big, values, p0):
    """The EEDPs of the grid point nearest to ``q`` (as :func:`_table_lookup`), into values, p0."""
    s0, s1, s2, s3 = int(small[3]), int(small[4]), int(small[5]), int(small[6])
    at = _HEAD
    i = _nearest(small[at:at + s0], q[1])
    at += s0
    j = _nearest(small[at:at + s1], q[2])
    at += s1
    k = _nearest(small[at:at + s2], q[3])
    at += s2
    m = _nearest(small[at:at + s3], q[4])
    row = 2 * small.size + (((i * s1 + j) * s2 + k) * s3 + m) * N_EEDP
    for e in range(N_EEDP):
        values[e] = big[row + e]
    for e in range(N_P):
        p0[e] = values[N_LAMBDA + e]


@numba.njit(cache=True, nogil=True, inline="always")
def _approximated_tick(q, dq, sp, addresses, m):
    """:func:`approximated_pose` and :func:`approximated_position` for ``m`` coordinates."""
    (joint_jacobians, t_joint, R_joint, position, R, A, b_minus_g, g_hold, buffer,
     source) = _law.addressed(addresses, 6)
    small = source[0:2 * int(source[0:2].view(np.float64)[0])].view(np.float64)
    if not _inside(small, q):
        return _law.OUTSIDE
    n = 6
    frames, values, p0, mu0, L0, S1, S2, S3, X = _law.approximated_views(buffer, n)
    for i in range(3):  # the tool's placement: its joint's, then the frame's in it
        s = t_joint[i]
        for k in range(3):
            s += R_joint[i, k] * frames[k]
        position[i] = s
        for j in range(3):
            s = 0.0
            for k in range(3):
                s += R_joint[i, k] * frames[3 + 3 * k + j]
            R[i, j] = s
    wx, wy, wz = t_joint[0] - frames[15], t_joint[1] - frames[16], t_joint[2] - frames[17]
    for k in range(3):  # the wrist centre (fixed in the wrist's links) from the shoulder
        wx += R_joint[0, k] * frames[12 + k]
        wy += R_joint[1, k] * frames[12 + k]
        wz += R_joint[2, k] * frames[12 + k]
    if small[1] == POLY:
        _poly_into(q, math.sqrt(wx * wx + wy * wy + wz * wz), wz, small, source, values, p0)
    else:
        _table_into(q, small, source, values, p0)
    (Lam, _, mu, p, _, _, _, _, _, _, _, _, _, J, h, _, _, _, _, _, _, _, _) = _law._views(
        buffer, n)
    _assemble_into(values, p0, q, dq, Lam, mu, p, mu0, L0, S1, S2, S3)
    support = int(frames[21])
    point_jacobian(joint_jacobians, position, support, J)
    point_acceleration_of_rates(joint_jacobians, dq, position, support, h)
    if frames[18] != 0.0 or frames[19] != 0.0 or frames[20] != 0.0:  # a tool offset
        rho, omega = L0[0], L0[1]  # (scratch: L0 is free after the assembly)
        for i in range(3):
            rho[i] = R[i, 0] * frames[18] + R[i, 1] * frames[19] + R[i, 2] * frames[20]
            s = 0.0
            for k in range(n):
                s += J[3 + i, k] * dq[k]
            omega[i] = s
        tool_point(Lam, mu, p, rho, omega, S1)
    implied_joint_model(Lam, mu, p, J, h, A, b_minus_g, g_hold, X, n)
    return _law.law_tick(A, b_minus_g, g_hold, position, R, q, dq, sp, m, m == 6, buffer, n)


@numba.njit(cache=True, nogil=True)
def approximated_pose(q, dq, sp, addresses):
    r"""One servo tick of a pose task on an approximation's EEDPs, after Pinocchio's kinematics.

    Pinocchio's ``computeJointJacobians`` gives the joints' placements and Jacobians (no A, no
    b, no g); this kernel does the rest in one call (docs/eedp.md, "The approximated tick").
    It reads and writes ``q``, ``dq``, the set-point row ``sp`` and the arrays at
    ``addresses`` (:func:`_law.addressed`: Pinocchio's, the controller's buffer and the
    source's :meth:`Approximation.runtime`):

    1. outside the source's domain, nothing: it returns :data:`_law.OUTSIDE` (the controller
       then runs the exact tick);
    2. the tool's placement from its joint's (Pinocchio's ``data.oMi`` of it) and the
       buffer's frames row (:func:`_law.approximated_views`), written to Pinocchio's frame
       (``data.oMf``) as ``updateFramePlacement`` would;
       the wrist centre's (r0, z0) from the same joint's placement (the centre of a spherical
       wrist is fixed in each of its links);
    3. the EEDPs at (0, q*): the polynomials (:func:`_poly_into`) or the look-up
       (:func:`_table_into`) of ``source`` (:meth:`Approximation.runtime`); the flange's
       Lambda, mu, p by the rotation by q1 (:func:`_assemble_into`);
    4. the tool's J and h (:func:`point_acceleration_of_rates`: no ``data.dJ``); with a tool
       offset, the tool point's EEDPs from the flange's (:func:`tool_point`);
    5. the joint-space model they imply, :math:`\hat A = J^T \hat\Lambda J`,
       :math:`\hat b - \hat g = J^T(\hat\mu + \hat\Lambda h - \hat p)`,
       :math:`-\hat g = -J^T \hat p` (:func:`implied_joint_model`), into Pinocchio's
       data.M, data.nle and data.g (where the controller's other parts read the model);
    6. the exact tick's law on them (:func:`_law.law_tick`): the approximated EEDPs as they
       are, :math:`\Gamma = J^T(\hat\Lambda F_m + \hat\mu - \hat p)`, then the joint limits'
       potential, the rate and torque limits and the compliance's watch, on :math:`\hat A`
       and :math:`\hat b - \hat g`.

    Returns:
        The tick's status (:func:`_law.law_tick`), :data:`_law.OUTSIDE`, or
        :data:`_law.NOT_POSITIVE` if :math:`\hat A` is not positive definite (the controller
        then runs the exact tick).
    """
    return _approximated_tick(q, dq, sp, addresses, 6)


@numba.njit(cache=True, nogil=True)
def approximated_position(q, dq, sp, addresses):
    r""":func:`approximated_pose` for a position task (m = 3).

    Steps 1-5 as for a pose; then the EEDPs of the position from the implied model, eq. (45)
    on :math:`\hat A` (the same as :math:`\Lambda_p = ((\hat\Lambda^{-1})_{pp})^{-1}`,
    :math:`\mu_p = \Lambda_p (\hat\Lambda^{-1} \hat\mu)_p`,
    :math:`p_p = \Lambda_p (\hat\Lambda^{-1} \hat p)_p`: docs/eedp.md), the law with the null
    space's posture, and the limits, as the exact tick.
    """
    return _approximated_tick(q, dq, sp, addresses, 3)
