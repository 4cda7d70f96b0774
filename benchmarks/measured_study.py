"""Wall time of a study on measured-like records: configuration B, the empty structure and three persons,
five candidate models each (15 calibrations and evidences), 40 FRF points per record.

The records come from the virtual laboratory with realism = "measured-like" (8 % gain scatter between hits,
frequency and damping drift, a 3 ms channel delay, 0.5 N force noise, records cleaned to zeros before the
impact and after 16 s). Prints the phase times, the stage times and how many models converged.

    python benchmarks/measured_study.py
"""

from __future__ import annotations

import tempfile
import time

from hsiloop.study import parse_study, run_studies

MODELS = {
    "PID": ("PID", '"table_4_3"'),
    "PI": ("PI", '"table_4_3"'),
    "PD": ("PD", '"table_4_3"'),
    "SDOF body": ("SDOFBody", '"body_sdof_literature"'),
    "mass": ("Mass", '{ m = { distribution = "LogNormal", mu = 4.28, sigma = 0.21 } }'),
}


def study_text() -> str:
    parts = [
        """
[study]
name = "measured-like B"
seed = 7

[data]
virtual_lab = { configuration = "B", seed = 5, realism = "measured-like" }

[frf]
exponential_tau_s = 4.0
force_window_s = 0.2
selection = { method = "band", omega_min_rad_s = 17.0, omega_max_rad_s = 29.5 }

[structure]
model = "PolesZeros"
priors = { table = "table_3_2", K = { distribution = "Uniform", lower = 1.0e-6, upper = 0.5 } }
"""
    ]
    for person in ("P1", "P2", "P3"):
        for label, (occupant, priors) in MODELS.items():
            parts.append(f'''
[models."{person} {label}"]
occupant = "{occupant}"
occupant_name = "{person}"
condition = "{person}"
priors = {priors}
''')
    parts.append("""
[sampler]
n_tmcmc = 1000
n_chains = 32
n_iterations = 6000
burn_in = 3000
max_iterations = 96000

[evidence]
neval = 5000
n_repeats = 10
tmcmc_runs = 3
tmcmc_samples = 1000
""")
    return "".join(parts)


def main() -> None:
    study = parse_study(study_text(), "<measured-like B>")
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        summary = run_studies([study], f"{folder}/out", progress=False)
        total = time.perf_counter() - start
    s = summary.studies["measured-like B"]
    ok = s.calibrated()
    converged = [m for m, e in ok.items() if e.diagnostics.converged]
    print(f"phases: {summary.phase_times_s}; workers {summary.workers}; total {total:.0f} s")
    print(
        f"calibrated {len(ok)} of {len(s.models)}, converged {len(converged)}; failed: "
        f"{', '.join(m for m in s.models if m not in ok) or 'none'}"
    )
    for stage, seconds in s.run_times_s.items():
        print(f"  {stage}: {seconds:.1f} s")
    for condition, sel in s.model_selection.items():
        print(f"  {condition}: order {' > '.join(sel.order)}")


if __name__ == "__main__":
    main()
