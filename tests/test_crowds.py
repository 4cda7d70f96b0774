"""Crowds on modal structures (issue 14) against what hsiloop did not write: eq. 2.8 for one point, the assembled
M, C, K of structure plus bodies, the dense state matrix's eigenvalues, and the closed-form two-DOF system."""

from __future__ import annotations

import numpy as np
import pytest

from hsiloop import PD, PI, PID, SDOF, ClosedLoop, SDOFBody
from hsiloop.crowds import Crowd, ModalStructure, OccupantGroup, istructe_passive
from hsiloop.errors import HsiloopError


def _chain(n: int = 4):
    """A supported chain of n masses with Rayleigh damping (classical), 3-25 Hz."""
    masses = np.linspace(800.0, 1400.0, n)
    k = np.zeros((n, n))
    springs = np.linspace(4e6, 2e6, n + 1)
    for i in range(n):
        k[i, i] += springs[i] + springs[i + 1]
        if i + 1 < n:
            k[i, i + 1] = k[i + 1, i] = -springs[i + 1]
    m = np.diag(masses)
    c = 0.4 * m + 2e-4 * k
    return m, c, k


@pytest.mark.parametrize(
    "occupants",
    [
        [PI(kp=33.7, ti=0.036)],
        [PID(kp=250.0, td=0.07, ti=0.02), SDOFBody(m=75.0, c=1800.0, k=7.1e4)],
        [PD(kp=20.0, td=0.002), PI(kp=121.1, ti=1.23), PI(kp=129.8, ti=0.218)],
    ],
)
def test_colocated_occupants_on_one_mode_are_eq_2_8(occupants):
    """One mode, one point: the modal form is ClosedLoop's G / (1 + G sum H) to 1e-10."""
    floor = ModalStructure.from_sdof(m=350.8, c=28.9, k=383e3)
    crowd = Crowd.at_points(floor, [(o, "point") for o in occupants])
    loop = ClosedLoop(SDOF(m=350.8, c=28.9, k=383e3), {f"p{i}": o for i, o in enumerate(occupants)})
    s = 1j * np.linspace(5.0, 80.0, 300) + 1.0 / 1.5
    np.testing.assert_allclose(crowd.frf(s, "point", "point"), loop.evaluate(s), rtol=1e-10)
    if loop.is_stable():
        structural = loop.modes()
        f = crowd.modes().natural_frequency_hz[0]
        nearest = structural.natural_frequency_hz[np.argmin(np.abs(structural.natural_frequency_hz - f))]
        assert f == pytest.approx(nearest, rel=1e-9)


def _dense(m, c, k, dofs, bodies):
    """Structure plus SDOF bodies, each its own degree of freedom tied to the structure by (k_b, c_b)."""
    n, nb = m.shape[0], len(bodies)
    big = [np.zeros((n + nb, n + nb)) for _ in range(3)]
    for a, base in zip(big, (m, c, k)):
        a[:n, :n] = base
    for j, (d, (mb, cb, kb)) in enumerate(zip(dofs, bodies)):
        b = n + j
        big[0][b, b] = mb
        for a, v in ((big[1], cb), (big[2], kb)):
            a[d, d] += v
            a[b, b] += v
            a[d, b] -= v
            a[b, d] -= v
    return big


@pytest.mark.parametrize("n_bodies", [1, 7, 50])
def test_bodies_at_distinct_points_against_the_assembled_dense_model(n_bodies):
    rng = np.random.default_rng(n_bodies)
    m, c, k = _chain()
    floor = ModalStructure.from_mdof(m, c, k, {f"dof{i}": i for i in range(4)})
    dofs = rng.integers(0, 4, n_bodies)
    bodies = [(rng.uniform(50, 100), rng.uniform(500, 3000), rng.uniform(3e4, 1.5e5)) for _ in range(n_bodies)]
    crowd = Crowd.at_points(floor, [(SDOFBody(m=b[0], c=b[1], k=b[2]), f"dof{d}") for d, b in zip(dofs, bodies)])
    big = _dense(m, c, k, dofs, bodies)
    s = 1j * np.linspace(10.0, 200.0, 120) + 0.3
    dense = np.array(
        [x**2 * np.linalg.solve(big[0] * x**2 + big[1] * x + big[2], np.eye(len(big[0]))[:, 1])[3] for x in s]
    )
    np.testing.assert_allclose(crowd.frf(s, "dof3", "dof1"), dense, rtol=1e-9)


@pytest.mark.parametrize("n_bodies", [3, 200])
def test_occupied_modes_are_the_dense_eigenvalues_one_to_one(n_bodies):
    rng = np.random.default_rng(100 + n_bodies)
    m, c, k = _chain()
    floor = ModalStructure.from_mdof(m, c, k, {f"dof{i}": i for i in range(4)})
    dofs = rng.integers(0, 4, n_bodies)
    bodies = [(rng.uniform(50, 100), rng.uniform(500, 3000), rng.uniform(3e4, 1.5e5)) for _ in range(n_bodies)]
    crowd = Crowd.at_points(floor, [(SDOFBody(m=b[0], c=b[1], k=b[2]), f"dof{d}") for d, b in zip(dofs, bodies)])
    found = crowd.modes().pole
    big_m, big_c, big_k = _dense(m, c, k, dofs, bodies)
    size = big_m.shape[0]
    minv = np.linalg.inv(big_m)
    state = np.block([[np.zeros((size, size)), np.eye(size)], [-minv @ big_k, -minv @ big_c]])
    eig = np.linalg.eigvals(state)
    for p in found:
        assert np.min(np.abs(eig - p)) <= 1e-8 * abs(p)
    assert len(set(np.round(found, 6))) == 4  # one-to-one with the four empty modes


def test_the_istructe_passive_crowd_on_one_mode_is_the_closed_form_two_dof_system():
    # A grandstand mode (6 Hz, 2 %, 40 t modal mass) and 150 spectators of 80 kg at its antinode.
    mode = ModalStructure(np.array([6.0]), np.array([0.02]), np.array([40e3]), {"antinode": np.ones(1)})
    person = istructe_passive(80.0)
    assert np.sqrt(person.values[2] / person.values[0]) / (2 * np.pi) == pytest.approx(5.0)
    crowd = Crowd.at_points(mode, [(person, "antinode")] * 150)
    modes = crowd.modes()
    # The crowd as one SDOF of 150 x 80 kg on the modal mass: a 2-DOF system's eigenvalues, by hand.
    w, z, mc = 2 * np.pi * 6.0, 0.02, 150 * 80.0
    wc, zc = 2 * np.pi * 5.0, 0.40
    kc, cc = wc**2 * mc, 2 * zc * wc * mc
    big_m = np.diag([40e3, mc])
    big_k = np.array([[w**2 * 40e3 + kc, -kc], [-kc, kc]])
    big_c = np.array([[2 * z * w * 40e3 + cc, -cc], [-cc, cc]])
    minv = np.linalg.inv(big_m)
    eig = np.linalg.eigvals(np.block([[np.zeros((2, 2)), np.eye(2)], [-minv @ big_k, -minv @ big_c]]))
    p = modes.pole[0]
    nearest = eig[np.argmin(np.abs(eig - p))]
    assert modes.natural_frequency_hz[0] == pytest.approx(abs(nearest) / (2 * np.pi), rel=1e-8)
    assert modes.damping_ratio[0] == pytest.approx(-nearest.real / abs(nearest), rel=1e-8)
    assert modes.damping_ratio[0] > 0.05  # the crowd adds damping: a mass would not


def test_groups_of_individually_different_people_and_bad_input():
    floor = ModalStructure.from_mdof(*_chain(), {"a": 0, "b": 3})
    theta = np.column_stack([np.full(10, 75.0), np.linspace(1000, 2000, 10), np.linspace(5e4, 9e4, 10)])
    group = OccupantGroup(SDOFBody(), theta, np.tile(floor.mass_normalised("a"), (10, 1)))
    one_by_one = Crowd.at_points(floor, [(SDOFBody(m=t[0], c=t[1], k=t[2]), "a") for t in theta])
    s = 1j * np.linspace(10, 150, 40)
    np.testing.assert_allclose(Crowd(floor, [group]).frf(s, "b", "a"), one_by_one.frf(s, "b", "a"), rtol=1e-12)
    with pytest.raises(HsiloopError, match="no point 'c'"):
        floor.mass_normalised("c")
    with pytest.raises(HsiloopError, match="theta must be"):
        OccupantGroup(SDOFBody(), theta[:, :2], np.zeros((10, 4)))
    with pytest.raises(HsiloopError, match="not classical"):
        m, c, k = _chain()
        c = c.copy()
        c[0, 3] = c[3, 0] = 500.0
        ModalStructure.from_mdof(m, c, k, {"a": 0})


@pytest.mark.parametrize("n_people", [2, 20, 50])
def test_controllers_at_distinct_points_against_python_control_mimo_feedback(n_people):
    """PI controllers and SDOF bodies (the proper occupants) at distinct points: python-control's MIMO feedback of
    the modal state space (inputs and outputs at the load and every occupant) with the occupants' block diagonal."""
    control = pytest.importorskip("control")
    rng = np.random.default_rng(n_people)
    m, c, k = _chain()
    points = {f"dof{i}": i for i in range(4)}
    floor = ModalStructure.from_mdof(m, c, k, points)
    where = [f"dof{d}" for d in rng.integers(0, 4, n_people)]
    people = [
        PI(kp=rng.uniform(20, 130), ti=rng.uniform(0.05, 1.2))
        if i % 2
        else SDOFBody(m=rng.uniform(50, 100), c=rng.uniform(500, 3000), k=rng.uniform(3e4, 1.5e5))
        for i in range(n_people)
    ]
    crowd = Crowd.at_points(floor, list(zip(people, where)))
    # Modal state space, inputs [f_1 .. f_n, load], outputs [a_1 .. a_n, a_out]:
    # q'' = -w^2 q - 2 z w q' + Psi_in^T f;  a = Psi_out q''.
    psi_in = floor.mass_normalised([*where, "dof1"])
    psi_out = floor.mass_normalised([*where, "dof3"])
    w, z = floor.omega_rad_s, floor.damping_ratio
    nm = w.size
    stiff = np.hstack([-np.diag(w**2), -np.diag(2 * z * w)])
    structure = control.ss(
        np.vstack([np.hstack([np.zeros((nm, nm)), np.eye(nm)]), stiff]),
        np.vstack([np.zeros((nm, n_people + 1)), psi_in.T]),
        psi_out @ stiff,
        psi_out @ psi_in.T,
    )
    # The occupants block-diagonal (and a zero gain for the load), in negative feedback: f_j = -H_j a_j.
    blocks = []
    for p in people:
        r = p.rational().cancel_common_s()
        blocks.append(control.tf2ss(control.tf(r.full_numerator()[0], r.full_denominator()[0])))
    blocks.append(control.ss([], [], [], [[0.0]]))
    loop = control.feedback(structure, control.append(*blocks), sign=-1)
    s = 1j * np.linspace(10.0, 200.0, 60) + 0.2
    reference = np.array([loop(x)[n_people, n_people] for x in s])
    np.testing.assert_allclose(crowd.frf(s, "dof3", "dof1"), reference, rtol=1e-8)


def _synthetic_people(rng, n, mu, tau):
    """People drawn from a known population, each 'calibrated' to a correlated normal posterior around the truth."""
    phi = mu + tau * rng.standard_normal((n, 2))
    people = []
    for i in range(n):
        sd = np.array([0.05, 0.2]) * rng.uniform(0.5, 2.0)
        cov = np.diag(sd) @ np.array([[1.0, 0.5], [0.5, 1.0]]) @ np.diag(sd)
        centre = rng.multivariate_normal(phi[i], cov)
        people.append(np.exp(rng.multivariate_normal(centre, cov, 2000)))
    return people


def test_the_population_intervals_cover_the_known_population_over_replicates():
    """12 people of a known PI population (log kp ~ N(ln 80, 0.3), log ti ~ N(ln 0.3, 0.5)), 25 replicates: the 95 %
    intervals of the population mean and sd contain the truth in >= 88 % of them (each quantity)."""
    from hsiloop.crowds import fit_population

    mu, tau = np.array([np.log(80.0), np.log(0.3)]), np.array([0.3, 0.5])
    hits = np.zeros((2, 2))
    for rep in range(25):
        rng = np.random.default_rng(1000 + rep)
        population = fit_population(PI(), _synthetic_people(rng, 12, mu, tau), rng=rng, n_iterations=2000, burn_in=500)
        assert population.log_scale == (True, True)
        for j, name in enumerate(population.names):
            iv = population.intervals()[name]
            hits[0, j] += iv["mean"][0] <= mu[j] <= iv["mean"][1]
            hits[1, j] += iv["sd"][0] <= tau[j] <= iv["sd"][1]
    assert np.all(hits / 25 >= 0.88), hits / 25


def test_a_prior_flat_in_theta_is_divided_out_of_the_people_posteriors():
    """People calibrated under boxes flat in kp and ti: in log space each posterior is the likelihood times theta,
    N(centre + S 1, S) for a normal likelihood N(centre, S). Taken as the likelihood, the population mean is
    biased by about S (0.09 in log ti here); divided out, it covers the truth as the flat-in-log case does."""
    from hsiloop.crowds import fit_population

    mu, tau = np.array([np.log(35.0), np.log(0.04)]), np.array([0.25, 0.3])
    sd = np.array([0.1, 0.3])
    hits, shifts = np.zeros(2), []
    for rep in range(25):
        rng = np.random.default_rng(4000 + rep)
        phi = mu + tau * rng.standard_normal((10, 2))
        people = [np.exp(rng.normal(p + sd * rng.standard_normal(2) + sd**2, sd, (2000, 2))) for p in phi]
        flat = fit_population(
            PI(), people, rng=rng, n_iterations=1500, burn_in=500, prior_log_density=lambda t: np.zeros(len(t))
        )
        naive = fit_population(PI(), people, rng=rng, n_iterations=1500, burn_in=500)
        for j, name in enumerate(flat.names):
            lo, hi = flat.intervals()[name]["mean"]
            hits[j] += lo <= mu[j] <= hi
        shifts.append(np.median(naive.mean_draws, axis=0) - np.median(flat.mean_draws, axis=0))
    # The shift is S 1 to the draws' Monte Carlo error (2000 draws a person), and the intervals cover.
    np.testing.assert_allclose(np.mean(shifts, axis=0), sd**2, rtol=0.1)
    assert np.all(hits / 25 >= 0.88), hits / 25
    with pytest.raises(HsiloopError, match="fewer than 50 effective draws"):
        fit_population(PI(), people, rng=rng, prior_log_density=lambda t: 50.0 * np.log(t[:, 1]))


def test_crowds_drawn_from_a_population_give_bands_of_modes():
    from hsiloop.crowds import fit_population, predict_crowd

    rng = np.random.default_rng(5)
    population = fit_population(
        PI(),
        _synthetic_people(rng, 10, np.array([np.log(80.0), np.log(0.3)]), np.array([0.3, 0.5])),
        rng=rng,
        n_iterations=1500,
        burn_in=500,
    )
    floor = ModalStructure.from_mdof(*_chain(), {f"dof{i}": i for i in range(4)})
    psi = floor.mass_normalised([f"dof{i % 4}" for i in range(40)])
    s = 1j * np.linspace(10, 150, 30)
    prediction = predict_crowd(floor, population, psi, n_draws=30, rng=rng, s=s, output="dof3", input="dof1")
    assert prediction.natural_frequency_hz.shape == (30, 4) and prediction.frf.shape == (30, 30)
    lo, mid, hi = prediction.band(prediction.damping_ratio)
    assert np.all(lo <= mid) and np.all(mid <= hi) and np.all(hi > lo)
    assert np.all(mid > floor.damping_ratio)  # forty PI people add damping to every mode
    # On a pool of two worker processes, in chunks: the same numbers (the crowds are drawn in the caller).
    from concurrent.futures import ProcessPoolExecutor

    again = np.random.default_rng(11)
    serial = predict_crowd(floor, population, psi, n_draws=12, rng=again, s=s, output="dof3", input="dof1")
    with ProcessPoolExecutor(2) as pool:
        pooled = predict_crowd(
            floor,
            population,
            psi,
            n_draws=12,
            rng=np.random.default_rng(11),
            s=s,
            output="dof3",
            input="dof1",
            executor=pool,
        )
    # 1e-12: the same arithmetic, up to BLAS threading in another process
    np.testing.assert_allclose(pooled.natural_frequency_hz, serial.natural_frequency_hz, rtol=1e-12)
    np.testing.assert_allclose(pooled.frf, serial.frf, rtol=1e-12)
    np.testing.assert_array_equal(pooled.overlap, serial.overlap)
    with pytest.raises(HsiloopError, match="at least three people"):
        fit_population(PI(), _synthetic_people(rng, 2, np.zeros(2), np.ones(2)), rng=rng)


CROWD_SECTION = """
[crowd]
natural_frequency_hz = [4.2, 9.0]
damping_ratio = [0.012, 0.015]
modal_mass_kg = [9000.0, 12000.0]
shapes = {{ midspan = [1.0, 0.05], quarter = [0.71, 1.0] }}
positions = {{ midspan = 20, quarter = 10 }}
scale = [0.5, 1.0, 2.0]
n_draws = {n_draws}
{who}
frf = {{ output = "midspan", input = "quarter", frequency_hz = [2.0, 12.0], n_points = 80 }}
"""


def test_a_study_crowd_runs_from_the_command_line_checkpoints_and_resumes(tmp_path):
    import json

    from hsiloop.cli import main
    from hsiloop.study import load_study, validate_summary

    from .test_reliability import _study

    study = _study(tmp_path)
    study.write_text(study.read_text() + CROWD_SECTION.format(n_draws=12, who='model = "PI"'))
    out = tmp_path / "out"
    assert main(["crowd", str(study), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    validate_summary(summary)
    crowd = summary["studies"]["tiny"]["crowd"]
    assert [s["n_people"] for s in crowd["sizes"]] == [15, 30, 60] and crowd["n_draws"] == 12
    for r in range(2):  # more people: lower frequencies and more damping, mode by mode
        f = [s["modes"][r]["frequency_hz"]["median"] for s in crowd["sizes"]]
        z = [s["modes"][r]["damping_ratio"]["median"] for s in crowd["sizes"]]
        assert f[0] > f[1] > f[2] and z[0] < z[1] < z[2] and z[0] > crowd["empty_modes"][r]["damping_ratio"]
    files = summary["studies"]["tiny"]["files"]["figures"]
    assert {"crowd_modes", "crowd_frf"} <= set(files)
    assert "The crowd" in (out / "report.html").read_text()
    assert (out / ".hsiloop" / "checkpoints" / "tiny" / "crowd.npz").exists()
    # Resumed: the crowd stage comes from its checkpoint, the same numbers.
    assert main(["crowd", str(study), "--out", str(out), "--quiet", "--workers", "1", "--resume"]) == 0
    assert json.loads((out / "summary.json").read_text())["studies"]["tiny"]["crowd"] == crowd
    # A reference crowd needs no calibration of its own; a study without [crowd] is one clear line.
    reference = load_study(study).crowd
    assert reference.model == "PI"


@pytest.mark.parametrize(
    "who, message",
    [
        ('model = "PJ"', "expected one of 'PI', 'PD'"),
        ('population = ["PI", "PD"]', "three or more different candidates"),
        ('reference = "istructe_passive"\nmodel = "PI"', "exactly one of"),
    ],
)
def test_bad_crowd_sections_are_one_line(tmp_path, who, message):
    # (the declared settings' own checks are in test_bad_crowd_settings_name_their_key below)
    from hsiloop.study import load_study

    from .test_reliability import _study

    study = _study(tmp_path)
    study.write_text(study.read_text() + CROWD_SECTION.format(n_draws=5, who=who))
    with pytest.raises(HsiloopError, match=message):
        load_study(study)


@pytest.mark.parametrize(
    "old, new, message",
    [
        (
            "damping_ratio = [0.012, 0.015]",
            "damping_ratio = [0.012]",
            r"crowd.natural_frequency_hz \(line \d+\): .*one value per mode, received 2, 1, 2",
        ),
        (
            "quarter = [0.71, 1.0] }",
            "quarter = [0.71] }",
            r"crowd.shapes.quarter \(line \d+\): expected 2 shape values",
        ),
        ("midspan = 20, quarter = 10", "midspan = 20, top = 10", r"crowd.positions.top .*received 'top'"),
        ("midspan = 20, quarter = 10", "midspan = 0, quarter = 10", r"crowd.positions.midspan .*an integer >= 1"),
        ('model = "PI"', 'reference = "istructe_pasive"', r"did you mean 'istructe_passive'"),
        ("frequency_hz = [2.0, 12.0]", "frequency_hz = [12.0, 2.0]", r"crowd.frf.frequency_hz .*\[low, high\]"),
        ('output = "midspan"', 'output = "mid"', r"crowd.frf.output .*received 'mid'"),
        ("scale = [0.5, 1.0, 2.0]", "scale = [0.5, 1.0, 20000.0]", r"at most 100,000 people in a crowd"),
        ("natural_frequency_hz = [4.2, 9.0]", "natural_frequency_hz = [4.2, -9.0]", r"natural_frequency_hz\[1\] .*> 0"),
        ("n_draws = 5", "n_draws = 5\nextra = 1", r"crowd.extra .*unknown key 'extra'"),
    ],
)
def test_bad_crowd_settings_name_their_key(tmp_path, old, new, message):
    # [crowd] is validated from CrowdSpec's declaration (settings declared once): key path, line, expected, received.
    from hsiloop.study import load_study

    from .test_reliability import _study

    study = _study(tmp_path)
    section = CROWD_SECTION.format(n_draws=5, who='model = "PI"')
    assert old in section
    study.write_text(study.read_text() + section.replace(old, new))
    with pytest.raises(HsiloopError, match=message):
        load_study(study)


def test_the_crowd_command_needs_a_crowd_section(tmp_path, capsys):
    from hsiloop.cli import main

    from .test_reliability import _study

    assert main(["crowd", str(_study(tmp_path)), "--out", str(tmp_path / "o")]) == 2
    assert "no [crowd] section" in capsys.readouterr().err and not (tmp_path / "o").exists()


def test_a_reference_crowd_needs_no_calibration(tmp_path):
    from hsiloop.study import load_study, prepare
    from hsiloop.study.crowd_stage import run_crowd
    from hsiloop.study.pipeline import stage_graph

    from .test_reliability import _study

    study = _study(tmp_path)
    study.write_text(
        study.read_text() + CROWD_SECTION.format(n_draws=50, who='reference = "istructe_passive"\nmass_kg = 80.0')
    )
    prepared = prepare(load_study(study))
    assert stage_graph(prepared)["crowd"] == ()
    result = run_crowd(prepared, {}, seed=1)
    assert result.natural_frequency_hz.shape == (3, 1, 2)  # one draw: the reference is deterministic
    assert "istructe_passive" in result.who


def test_continuation_from_another_crowd_finds_the_same_modes():
    rng = np.random.default_rng(11)
    floor = ModalStructure.from_mdof(*_chain(), {f"dof{i}": i for i in range(4)})
    psi = floor.mass_normalised([f"dof{i % 4}" for i in range(60)])
    theta_a = np.column_stack([rng.uniform(20, 130, 60), rng.uniform(0.05, 1.2, 60)])
    theta_b = np.column_stack([rng.uniform(20, 130, 60), rng.uniform(0.05, 1.2, 60)])
    a = Crowd(floor, [OccupantGroup(PI(), theta_a, psi)])
    b = Crowd(floor, [OccupantGroup(PI(), theta_b, psi)])
    cold = b.modes().pole
    warm = b.modes(start=(a, a.modes().pole), initial_step=1.0).pole
    np.testing.assert_allclose(warm, cold, rtol=1e-9)
    with pytest.raises(HsiloopError, match="same structure"):
        b.modes(start=(Crowd(ModalStructure.from_sdof(m=1.0, c=0.1, k=1.0), []), cold[:1]))


def test_people_with_the_same_parameters_share_one_coupling_term():
    # Identical bodies are summed once (their outer products added first): the same FRF and modes as every body
    # counted on its own (one group each), to rounding.
    floor = ModalStructure.from_mdof(*_chain(), {f"dof{i}": i for i in range(4)})
    psi = floor.mass_normalised([f"dof{i % 4}" for i in range(30)])
    body = [75.0, 1500.0, 7e4]
    together = Crowd(floor, [OccupantGroup(SDOFBody(), np.tile(body, (30, 1)), psi)])
    apart = Crowd(floor, [OccupantGroup(SDOFBody(), np.array([body]), psi[i : i + 1]) for i in range(30)])
    assert together._outer[0].shape[0] == 1 and len(apart._outer) == 30
    s = 1j * np.linspace(5.0, 150.0, 40)
    np.testing.assert_allclose(together.frf(s, "dof3", "dof0"), apart.frf(s, "dof3", "dof0"), rtol=1e-12)
    np.testing.assert_allclose(together.modes().pole, apart.modes().pole, rtol=1e-10)


def test_occupant_poles_are_each_bodys_own_and_counted_per_copy():
    floor = ModalStructure.from_mdof(*_chain(), {f"dof{i}": i for i in range(4)})
    psi = floor.mass_normalised([f"dof{i % 4}" for i in range(12)])
    rng = np.random.default_rng(4)
    bodies = np.vstack(
        [
            np.tile([75.0, 1500.0, 7e4], (5, 1)),
            np.column_stack([rng.uniform(50, 90, 7), rng.uniform(300, 2000, 7), rng.uniform(3e4, 1e5, 7)]),
        ]
    )
    crowd = Crowd(floor, [OccupantGroup(SDOFBody(), bodies, psi), OccupantGroup(PI(), [[33.7, 0.036]] * 12, psi)])
    poles, counts = crowd.occupant_poles()
    # numpy's roots of m s^2 + c s + k, one per distinct body (the copies share one, counted five times).
    expected: dict[complex, int] = {}
    for m, c, k in bodies:
        root = max(np.roots([m, c, k]), key=lambda r: r.imag)
        expected[complex(np.round(root, 8))] = expected.get(complex(np.round(root, 8)), 0) + 1
    assert {complex(np.round(p, 8)): int(n) for p, n in zip(poles, counts)} == expected  # PI: no poles of its own
    modes = crowd.modes()
    brute = [sum(n for p, n in zip(poles, counts) if abs(p - s) < abs(s.real)) for s in modes.pole]
    np.testing.assert_array_equal(crowd.overlap(modes), brute)


def test_modes_that_depend_on_the_path_are_the_ones_overlapping_the_bodies_own():
    # 10,000 SDOF bodies of spread frequencies on a 20-mode plate (the benchmark's crowd): where their poles fall
    # within a mode's half-power band, the root found depends on the continuation's step; everywhere else the two
    # paths agree to 1e-8, so a mode that overlap() does not flag is the structure's, whatever the path.
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location(
        "crowd_scale", Path(__file__).resolve().parents[1] / "benchmarks" / "crowd_scale.py"
    )
    assert spec is not None and spec.loader is not None
    benchmark = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(benchmark)
    structure = benchmark.structure

    differing = 0
    for seed in (1, 2, 3):
        rng = np.random.default_rng(seed)
        floor, shapes = structure(20, 10_000, rng)
        theta = np.exp(np.log([75.0, 1500.0, 7e4]) + np.array([0.15, 0.3, 0.3]) * rng.standard_normal((10_000, 3)))
        crowd = Crowd(floor, [OccupantGroup(SDOFBody(), theta, shapes / np.sqrt(floor.modal_mass_kg))])
        coarse, fine = crowd.modes(), crowd.modes(initial_step=0.02)
        differ = np.abs(coarse.pole - fine.pole) > 1e-8 * np.abs(coarse.pole)
        flagged = (crowd.overlap(coarse) > 0) & (crowd.overlap(fine) > 0)
        assert np.all(flagged[differ]), seed
        assert 0 < np.sum(crowd.overlap(coarse) > 0) < 20
        differing += int(differ.sum())
    assert differing > 0  # the case the flag is for does occur here
