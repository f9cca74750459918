"""Every term of ``J`` (:mod:`percussion.functional.terms`) checked the same way, and every
reported total against its parts.

One generic test per property, parametrized over the term list, on the distorted mesh of
``test_functional`` (non-parallelogram cells, a contact with ``lambda_n ≠ lambda_t`` and
a struck face) and on its prism (two layers of hexahedra, 3-D random fields), with a
random damage before and random fields: each term's ``U``- and
``β``-derivatives against central finite differences of its value; its velocity-step
quadratic part and damage-step Hessian against the value (exact for a quadratic); its
cone form at ``t = t̃ = ||e||`` equal to the value, above it elsewhere, and scaled the way
the velocity step scales it; the radius of its subdifferential at a rigid point; its heat
plus its stored energy minus the work supplied equal to its work, computed here from the
derivatives. (The values against closed forms: ``test_functional``, whose functions are
views of the terms.) A new term in ``TERMS`` gets these tests for free.

Then the consumers and the totals: the velocity step's and the damage step's quadratic
models against ``J``; the KKT residual's ``total`` against its parts; the energy balance
against its parts; the thermal heat against its parts; a start's route counts and
``degraded`` against its history records.

Mutations checked (each made in a scratch copy of ``src/``, the named tests seen to fail):

- values (``functional.terms``): Norton–Hoff ``2μ/q`` → ``2.1μ/q``, ``(β- + β)/2`` → ``β``;
  concave exponent ``r`` → ``r + 0.01``: the derivative, cone-form and step tests of the term.
- ``U``-derivatives: kinetic force sign, contact force × 2, external force sign, the
  Norton–Hoff stress exponent ``q − 2`` → ``q − 1``, the concave stress ``λ`` → ``2λ``:
  test_U_derivative_*, test_heat_plus_stored_* (and the step part for the quadratic terms).
- ``β``-derivatives: Norton–Hoff ``μ/q`` → ``μ/2q``, viscosity ``2c`` → ``c``, gradient
  sign, cohesion ``2w`` → ``w``: test_beta_derivative_*, test_the_damage_step_*,
  test_heat_plus_stored_*; the Hessians (viscosity ``2c`` → ``c``, gradient dropped):
  test_the_damage_step_*.
- velocity-step parts: kinetic linear part sign, contact quadratic × 2:
  test_the_velocity_step_*; cone coefficients: concave slope ``2λ`` → ``λ``, its constant
  without ``−2λ``, its scale dropped, Norton–Hoff ``scale**q`` → ``scale``, ``2μ/q`` →
  ``μ/q``: test_the_cone_form_*, test_the_velocity_step_is_J_*; the rigid radius
  ``q − 1`` → ``q − 2`` and ``inf`` → 0: test_the_subdifferential_*, test_the_kkt_total_*.
- heat and stored energy: kinetic stored sign, concave heat ``λ`` → ``2λ``, the damage
  drive ``μ/2q`` → ``μ/q``, the Norton–Hoff stress work without ``b``, viscosity heat × 2,
  gradient heat ``k/2`` → ``k``, gradient stored dropped, cohesion stored sign, the contact
  facet heat × 0.5 or with a lumped mass or with ``lambda_n`` for ``lambda_t``, the external
  supplied sign: test_heat_plus_stored_* (and test_the_heat_is_the_sum_*). (The facet mass
  lumped in ``operators`` changes the value and the heat alike: test_functional sees it.)
- ``Functional``: ``convex()`` keeping the concave term, the concave term kept at
  ``λ = 0``: test_J_is_the_list_*; the rigid-point projection skipped: test_the_stress_*;
  the power part dropped from ``point_costs``, only the first quadratic part summed:
  test_the_velocity_step_is_J_*; ``force(smooth_only)`` seeing every term:
  test_the_kkt_total_*; the damage step without its drive: test_the_damage_step_is_J_*.
- totals: the KKT ``total`` set to 0, without the damage part, without complementarity,
  the momentum without the terms' forces: test_the_kkt_total_*; the energy balance's gap
  without the contact, without ``r_N``'s work: test_the_energy_balance_*; the volume heat
  without the bound reaction, without the terms' damage drive: test_the_heat_is_the_sum_*;
  ``degraded`` without the damage limit, without the redo: test_degraded_*; the Clarabel
  iterations not summed, a step counted twice: test_the_route_counts_*.
"""

import numpy as np
import pytest

from conftest import make
from hex_cases import discretize3d, prism_scenario
from test_functional import CELLS, NODES, SCENARIO
from percussion.discrete import discretize
from percussion.functional import TERM_NAMES, TERMS, Functional, objective, strain_rate_norm
from percussion.mesh import from_arrays
from percussion.mesh.prism import prism
from percussion.post.energy import energy_balance
from percussion.post.thermal import VOLUME_PARTS, heat
from percussion.result import Result
from percussion.solver.damage import DamageStatus, DamageStep
from percussion.solver.interior_point import IPMStatus
from percussion.solver.kkt import kkt_residual
from percussion.solver.report import start_report
from percussion.solver.velocity import VelocityRoute, VelocityStep

Q = 1.3
NAMES = [t.name for t in TERMS]


def scenario_data(**material):
    data = {**SCENARIO, "material": {**SCENARIO["material"], **material}}
    data["obstacles"] = [{**data["obstacles"][0], "lambda_s": None, "lambda_n": 0.83, "lambda_t": 0.29}]
    data["obstacles"][0].pop("lambda_s")
    return data


def scenario(**material):
    return make(scenario_data(**material))


DEPTH, LAYERS = 7.3, 2  # the 3-D body: the prism of the 2-D one, two layers of hexahedra


def make_problem(dim, **material):
    """The distorted 2-D problem, or (``dim = 3``) that of its prism, with a random damage before."""
    mesh = from_arrays(NODES, CELLS)
    if dim == 3:
        mesh = prism(mesh, DEPTH, LAYERS)
    beta_before = np.random.default_rng(11).uniform(0.5, 1.0, mesh.n_nodes)
    if dim == 3:
        return discretize3d(prism_scenario(scenario_data(**material), DEPTH), mesh, beta_before=beta_before)
    return discretize(scenario(**material), mesh=mesh, beta_before=beta_before)


@pytest.fixture(scope="module", params=[2, 3], ids=["2-D", "3-D"])
def problem(request):
    return make_problem(request.param)


@pytest.fixture(scope="module")
def J(problem):
    return Functional.of(problem, Q)


@pytest.fixture(scope="module")
def fields(problem):
    """A random ``(U, β)``: ``U`` of the size of ``U-``, ``0 ≤ β ≤ β-`` with some nodes at 0."""
    rng = np.random.default_rng(5)
    V = problem.velocity_scale()
    U = problem.U_before + V * rng.standard_normal(problem.U_before.size)
    beta = problem.beta_before * rng.uniform(0.0, 1.0, problem.n_nodes)
    beta[[2, 7]] = 0.0
    return U, beta


def term(J, name):
    return J.term(name)


def test_J_is_the_list_of_its_terms(J, problem, fields):
    U, beta = fields
    assert [t.name for t in J.terms] == list(TERM_NAMES) == NAMES
    values = J.values(U, beta)
    assert J.value(U, beta) == pytest.approx(sum(values.values()), rel=1e-14)
    assert objective(problem, U, beta, Q) == J.value(U, beta)
    assert all(v != 0.0 for v in values.values())  # each term counts at this point
    convex = J.convex()
    assert J.has_concave and not convex.has_concave
    assert [t.name for t in convex.terms] == [n for n in NAMES if n != "concave_dissipation"]
    assert convex.value(U, beta) == pytest.approx(J.value(U, beta) - values["concave_dissipation"], rel=1e-13)
    # λ = 0: no concave term at all (reported as 0)
    flat = Functional.of(make_problem(problem.dim, **{"lambda": 0.0}), Q)
    assert not flat.has_concave and flat.values(U, beta)["concave_dissipation"] == 0.0


@pytest.mark.parametrize("name", NAMES)
def test_U_derivative_is_that_of_the_value(J, problem, fields, name):
    """``force = ∂J_t/∂U`` against central differences in three random directions."""
    U, beta = fields
    t = term(J, name)
    rng = np.random.default_rng(1)
    g = t.force(U, beta)
    h = 1e-6 * problem.velocity_scale()
    for _ in range(3):
        d = rng.standard_normal(U.size)
        fd = (t.value(U + h * d, beta) - t.value(U - h * d, beta)) / (2 * h)
        assert g @ d == pytest.approx(fd, rel=1e-6, abs=1e-9 * (abs(t.value(U, beta)) + 1e-300) / problem.velocity_scale())


@pytest.mark.parametrize("name", NAMES)
def test_beta_derivative_is_that_of_the_value(J, problem, fields, name):
    """``damage_gradient = ∂J_t/∂β`` (None: the value does not depend on ``β``)."""
    U, beta = fields
    t = term(J, name)
    g = t.damage_gradient(beta, strain_rate_norm(problem, U))
    rng = np.random.default_rng(2)
    h = 1e-5
    for _ in range(3):
        d = rng.standard_normal(beta.size)
        fd = (t.value(U, beta + h * d) - t.value(U, beta - h * d)) / (2 * h)
        if g is None:
            assert fd == 0.0
        else:
            assert g @ d == pytest.approx(fd, rel=1e-7, abs=1e-12 * abs(t.value(U, beta)))
    assert (g is not None) == t.damage


@pytest.mark.parametrize("name", NAMES)
def test_the_velocity_step_part_is_the_value(J, problem, fields, name):
    """A term quadratic in ``U``: ``J_t(U) − J_t(0) = ½UᵀAU + bᵀU`` and ``∂J_t/∂U = AU + b``."""
    U, beta = fields
    t = term(J, name)
    part = t.velocity_quadratic()
    if part is None:  # a term of ||e|| (its cone form) or of β alone
        assert t.strain_rate or not np.any(t.force(U, beta))
        return
    A, b = part
    AU = np.zeros_like(U) if A is None else A @ U
    zero = np.zeros_like(U)
    assert 0.5 * U @ AU + b @ U == pytest.approx(t.value(U, beta) - t.value(zero, beta), rel=1e-12)
    np.testing.assert_allclose(AU + b, t.force(U, beta), rtol=1e-12, atol=1e-12 * np.abs(b).max())


@pytest.mark.parametrize("name", NAMES)
def test_the_damage_step_part_is_the_value(J, problem, fields, name):
    """``J_t`` is quadratic in ``β`` with the Hessian ``damage_hessian`` (None: zero)."""
    U, beta = fields
    t = term(J, name)
    if not t.damage:
        return
    T = strain_rate_norm(problem, U)
    other = np.clip(beta + 0.3 * np.random.default_rng(4).standard_normal(beta.size), 0.0, 1.0)
    d = other - beta
    H = t.damage_hessian()
    Hd = np.zeros_like(d) if H is None else H @ d
    expected = t.damage_gradient(beta, T) @ d + 0.5 * d @ Hd
    assert t.value(U, other) - t.value(U, beta) == pytest.approx(expected, rel=1e-10)
    np.testing.assert_allclose(t.damage_gradient(other, T) - t.damage_gradient(beta, T), Hd, atol=1e-9 * np.abs(Hd).max(initial=1.0))


@pytest.mark.parametrize("name", NAMES)
def test_the_cone_form_is_the_value_at_the_tangent_point_and_above_it_elsewhere(J, problem, fields, name):
    U, beta = fields
    t = term(J, name)
    tangent = strain_rate_norm(problem, U)
    form = t.cone_form(beta, tangent)
    if form is None:
        assert not t.strain_rate
        return
    assert form.at(tangent).sum() == pytest.approx(t.value(U, beta), rel=1e-12)
    rng = np.random.default_rng(6)
    for s in (1e-3, 0.1, 1.0, 10.0):
        other = U + s * problem.velocity_scale() * rng.standard_normal(U.size)
        gap = form.at(strain_rate_norm(problem, other)).sum() - t.value(other, beta)
        assert gap >= -1e-12 * abs(t.value(other, beta))
        if not t.concave:
            assert gap == pytest.approx(0.0, abs=1e-12 * abs(t.value(other, beta)))
    # as the velocity step scales it: weights w/Js, t = es t̂ (the constant is not the step's)
    Js, es = 3.7, 29.0
    scaled = t.cone_form(beta, tangent, problem.weights / Js, es)
    expected = (form.at(tangent) - form.constant) / Js
    np.testing.assert_allclose(scaled.at(tangent / es) - scaled.constant, expected, rtol=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_the_subdifferential_at_a_rigid_point(J, problem, fields, name):
    """``rigid_radius(t_r)`` bounds ``||Σ_t|| = coef(t)·t`` for every ``t ≤ t_r`` and is reached
    at ``t_r`` (infinite: the slope at 0 is)."""
    U, beta = fields
    t = term(J, name)
    if not t.strain_rate:
        return
    t_r = 0.37
    radius = np.broadcast_to(t.rigid_radius(t_r, beta), (problem.rule.n_points,))
    for s in (1e-9, 1e-3, 0.5, 1.0):
        ts = np.full(problem.rule.n_points, s * t_r)
        assert np.all(t.stress_coefficient(ts, beta) * ts <= radius * (1 + 1e-12))
    at = t.stress_coefficient(np.full(problem.rule.n_points, t_r), beta) * t_r
    if np.all(np.isfinite(radius)):
        np.testing.assert_allclose(at, radius, rtol=1e-13)
    else:
        tiny = np.full(problem.rule.n_points, 1e-12)
        assert np.all(t.stress_coefficient(tiny, beta) * tiny > 1e3 * at)


@pytest.mark.parametrize("name", NAMES)
def test_heat_plus_stored_energy_is_the_work(J, problem, fields, name):
    """``Σ heat + Σ stored − supplied = ∂J_t/∂U·(U + U-)/2 + ½ ∂J_t/∂β·[β]`` (``J`` is twice
    the physical potentials in ``β``)."""
    U, beta = fields
    t = term(J, name)
    mean = 0.5 * (U + problem.U_before)
    work = t.force(U, beta) @ mean
    g = t.damage_gradient(beta, strain_rate_norm(problem, U))
    if g is not None:
        work += 0.5 * g @ (beta - problem.beta_before)
    energy = t.energy(U, beta)
    parts = [float(np.sum(h)) for h in energy.heat.values()] + [float(np.sum(energy.stored)), energy.supplied]
    scale = sum(abs(x) for x in parts) + abs(work)
    assert energy.work == pytest.approx(work, abs=1e-12 * scale)
    assert energy.total_heat + float(np.sum(energy.stored)) - energy.supplied == pytest.approx(work, abs=1e-12 * scale)
    assert scale > 0


def test_the_stress_is_the_terms_and_the_projected_multiplier_at_rigid_points(J, problem, fields):
    """Where ``||e|| > t_r``: the sum of the terms' stresses; where ``||e|| ≤ t_r``: the
    multiplier, kept with the concave term (any stress), projected on the ball of radius
    ``μ b t_r^(q−1)`` without it."""
    U, beta = fields
    t = strain_rate_norm(problem, U)
    t_r = float(np.median(t))
    guess = 1e3 * np.random.default_rng(12).standard_normal((problem.rule.n_points, problem.n_strain))
    e = problem.strain_rate_at(U)
    for F in (J, J.convex()):
        stress, rigid = F.stress(U, beta, guess, t_r)
        np.testing.assert_array_equal(rigid, t <= t_r)
        assert 0 < rigid.sum() < rigid.size
        parts = sum(term.stress_coefficient(t, beta) for term in F.terms if term.strain_rate)
        np.testing.assert_allclose(stress[~rigid], (parts[:, None] * e)[~rigid], rtol=1e-13)
        if F.has_concave:
            np.testing.assert_array_equal(stress[rigid], guess[rigid])
        else:
            radius = F.term("plastic_dissipation").rigid_radius(t_r, beta)[rigid]
            assert np.all(np.linalg.norm(guess[rigid], axis=1) > radius)  # every multiplier outside the ball
            np.testing.assert_allclose(np.linalg.norm(stress[rigid], axis=1), radius, rtol=1e-13)
            np.testing.assert_allclose(stress[rigid] / np.linalg.norm(stress[rigid], axis=1)[:, None],
                                       guess[rigid] / np.linalg.norm(guess[rigid], axis=1)[:, None], rtol=1e-12)


# ----------------------------------------------------------------- the consumers of the terms


def test_the_velocity_step_is_J_to_its_quadratic_and_cone_parts(J, problem, fields):
    """The scaled step: ``Js(½ûᵀPû + cᵀû + Σ φ̂_g(t̂))`` is ``J`` less what does not change
    with ``U`` (the cone forms' constants, the quadratic terms at ``U = 0``, the terms of
    ``β`` alone) at ``t̃ = ||e(U)||``, for the full and the convex functional."""
    U, beta = fields
    tangent = strain_rate_norm(problem, U)
    for F in (J, J.convex()):
        step = VelocityStep(F, Q)
        u = U / step.V
        a, b = step.point_costs(beta, tangent)
        that = tangent / step.es
        modelled = step.Js * (0.5 * u @ (step.qp.P @ u) + step.qp.c @ u + a @ that + b @ that**Q)
        constant = sum(t.cone_form(beta, tangent).constant.sum() for t in F.terms if t.strain_rate)
        zero = sum(t.value(np.zeros_like(U), beta) for t in F.terms if not t.strain_rate)
        assert modelled + constant + zero == pytest.approx(F.value(U, beta), rel=1e-11)


def test_the_damage_step_is_J_in_beta(J, problem, fields):
    """``½βᵀHβ + lᵀβ`` of the damage step changes as ``J`` does between two damages."""
    U, beta = fields
    step = DamageStep(J)
    T = strain_rate_norm(problem, U)
    l = step.linear_term(T, Q)
    model = lambda b: 0.5 * b @ (step.H @ b) + l @ b  # noqa: E731
    other = problem.beta_before * 0.3
    assert model(other) - model(beta) == pytest.approx(J.value(U, other) - J.value(U, beta), rel=1e-11)
    np.testing.assert_allclose(step.gradient(beta, T, Q), J.damage_gradient(U, beta), rtol=1e-11,
                               atol=1e-11 * np.abs(l).max())


def test_the_kkt_total_sees_each_of_its_parts(J, problem, fields):
    """At a random state each part of the residual is non-zero; the total is their max and
    follows whichever part is made to dominate."""
    U, beta = fields
    rng = np.random.default_rng(8)
    ng, m, nc = problem.rule.n_points, problem.mesh.n_cells, problem.contact_nodes.size
    stress = rng.standard_normal((ng, problem.n_strain))
    pressure, reaction = rng.uniform(0, 1, m), rng.uniform(0, 1, nc)
    damage = DamageStep(J)

    def residual(**change):
        args = dict(U=U, beta=beta, pressure=pressure, reaction=reaction)
        args.update(change)
        return kkt_residual(J, args["U"], args["beta"], Q, stress, args["pressure"], args["reaction"], damage)

    base = residual()
    parts = ("momentum", "complementarity", "damage")
    assert all(base[k] > 0 for k in parts)
    assert base["total"] == max(base[k] for k in parts)
    # each part made the largest in turn: the total is that part
    big = {
        "complementarity": residual(pressure=-1e9 * np.ones(m)),
        "damage": residual(U=problem.U_before.copy(), pressure=np.zeros(m), reaction=np.zeros(nc)),
    }
    for k, out in big.items():
        assert out[k] == max(out[p] for p in parts) and out["total"] == out[k], k
    # the momentum part as the other parts' complement: its value from the terms' forces
    smooth = J.force(U, beta, smooth_only=True)
    internal = problem.strain_rate.T @ (problem.weights[:, None] * J.stress(U, beta, stress, 0.0)[0]).ravel()
    press = -(problem.mean_divergence.T @ (problem.mesh.cell_measures * pressure))
    react = problem.contact_operator.T @ reaction
    free = problem.free_dofs
    forces = [smooth, internal, press, react]
    expected = np.linalg.norm(sum(forces)[free]) / sum(np.linalg.norm(f[free]) for f in forces)
    assert base["momentum"] == pytest.approx(expected, rel=1e-10)


def fake_result(problem, U, beta, rng):
    """A :class:`Result` at an arbitrary state (multipliers drawn at random)."""
    sc = scenario() if problem.dim == 2 else prism_scenario(scenario_data(), DEPTH)
    return Result(sc, problem, U, beta, Q, rng.standard_normal((problem.rule.n_points, problem.n_strain)),
                  rng.uniform(0, 1, problem.mesh.n_cells), rng.uniform(0, 1, problem.contact_nodes.size),
                  kkt={}, converged=False, iterations=0, conic_iterations=0, wall_time_s=0.0)


def test_the_energy_balance_is_the_sum_of_its_parts(J, problem, fields):
    U, beta = fields
    r = fake_result(problem, U, beta, np.random.default_rng(9))
    e = energy_balance(r)
    mean = 0.5 * (U + problem.U_before)
    s = U + problem.U_before
    parts = {
        "dissipated_volume": float(problem.weights @ np.einsum("gi,gi->g", r.stress, problem.strain_rate_at(U))),
        "dissipated_contact": float(0.5 * s @ (problem.contact_mass @ s) + r.contact_reaction @ (problem.contact_operator @ mean)),
        "external_work": float(problem.external_load @ mean),
        "kinetic_energy_before": 0.5 * problem.material.rho * float(problem.U_before @ (problem.mass @ problem.U_before)),
        "kinetic_energy_after": 0.5 * problem.material.rho * float(U @ (problem.mass @ U)),
    }
    for k, v in parts.items():
        assert v != 0.0 and e[k] == pytest.approx(v, rel=1e-12), k
    gap = (parts["kinetic_energy_before"] + parts["external_work"] - parts["kinetic_energy_after"]
           - parts["dissipated_volume"] - parts["dissipated_contact"])
    assert e["discrepancy"] == pytest.approx(gap, rel=1e-10)


def test_the_heat_is_the_sum_of_its_parts_and_of_the_terms(J, problem, fields):
    U, beta = fields
    r = fake_result(problem, U, beta, np.random.default_rng(10))
    h = heat(r)
    assert set(h.parts) == set(VOLUME_PARTS)
    assert all(v != 0.0 for v in h.parts.values())
    assert h.volume.sum() == pytest.approx(sum(h.parts.values()), rel=1e-12)
    energies = J.energies(U, beta)
    for part in ("damage_viscosity", "damage_drive", "damage_gradient"):
        owner = [e.heat[part].sum() for e in energies.values() if part in e.heat]
        assert h.parts[part] == pytest.approx(sum(owner), rel=1e-12)
    assert h.stored["cohesion"] == pytest.approx(float(np.sum(energies["cohesion"].stored)), rel=1e-12)
    assert h.stored["gradient"] == pytest.approx(float(np.sum(energies["damage_gradient"].stored)), rel=1e-12)
    # the contact heat: the contact term's plus r_N's work, all of it on the contact cells
    mean = 0.5 * (U + problem.U_before)
    expected = energies["contact"].work + float(r.contact_reaction @ (problem.contact_operator @ mean))
    assert h.contact.sum() == pytest.approx(expected, rel=1e-12)
    assert np.all(h.contact[~h.contact_cell] == 0.0)


# ------------------------------------------------------------- a start's counts against its records


def record(route, status=IPMStatus.SOLVED, damage=DamageStatus.EXACT, ip=3, clarabel=0):
    return {"velocity_route": route.value, "velocity_status": status.value, "damage_status": damage.value,
            "ip_iterations": ip, "clarabel_iterations": clarabel}


def test_the_route_counts_are_the_records():
    history = [record(route, ip=i + 1, clarabel=2 * i) for i, route in enumerate(VelocityRoute)]
    history += [record(VelocityRoute.INTERIOR_POINT, IPMStatus.ALMOST_SOLVED, DamageStatus.PROJECTED_NEWTON, ip=7)]
    report = start_report(history)
    assert report.velocity_steps == len(history) == sum(report.routes.values())
    assert report.routes == {route.value: 1 + (route is VelocityRoute.INTERIOR_POINT) for route in VelocityRoute}
    assert report.ip_iterations == sum(h["ip_iterations"] for h in history)
    assert report.clarabel_iterations == sum(h["clarabel_iterations"] for h in history)
    assert (report.almost_solved, report.damage_fallback, report.damage_limit) == (1, 1, 0)


@pytest.mark.parametrize(
    "steps, degraded",
    [
        ([record(VelocityRoute.INTERIOR_POINT)], False),
        ([record(VelocityRoute.INTERIOR_POINT_REFINED)], False),
        ([record(VelocityRoute.CLARABEL)], False),
        ([record(VelocityRoute.INTERIOR_POINT, IPMStatus.ALMOST_SOLVED)], False),
        ([record(VelocityRoute.INTERIOR_POINT, damage=DamageStatus.PROJECTED_NEWTON)], False),
        ([record(VelocityRoute.CLARABEL_FALLBACK)], True),
        ([record(VelocityRoute.CLARABEL_REDO)], True),
        ([record(VelocityRoute.INTERIOR_POINT, damage=DamageStatus.LIMIT)], True),
    ],
    ids=["normal", "refined", "clarabel", "almost", "projected", "fallback", "redo", "damage limit"],
)
def test_degraded_sees_each_of_its_causes(steps, degraded):
    history = [record(VelocityRoute.INTERIOR_POINT)] * 2 + steps
    assert start_report(history).degraded is degraded
    assert start_report(history).to_dict()["degraded"] is degraded
