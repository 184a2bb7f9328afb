import os

import pytest

from microlathe_sim import Machine, MachineParams


@pytest.fixture(scope="session", autouse=True)
def _isolated_home(tmp_path_factory):
    """Tools that write under $HOME (rerun's CLI) write into a temporary folder instead."""
    old = os.environ.get("HOME")
    os.environ["HOME"] = str(tmp_path_factory.mktemp("home"))
    yield
    if old is not None:
        os.environ["HOME"] = old


@pytest.fixture(scope="session")
def machine():
    return Machine.load()


@pytest.fixture(scope="session")
def machine_rigid():
    """Hysteresis off and rigid Coulomb guide contacts (pre-sliding off): the laws of the
    rigid force balance."""
    return Machine.load(params=MachineParams(pzt_hysteresis=False, guide_presliding_um=0.0))


@pytest.fixture(scope="session")
def machine_linear():
    """The machine with the feed-PZT hysteresis switched off."""
    return Machine.load(params=MachineParams(pzt_hysteresis=False))


HEAVY_FIRST = (  # the slow tier's longest tests, longest first (pytest --durations=40, idle)
    "test_recovery_truth_inside_the_intervals",
    "test_quick_reproduce_writes_every_file_and_the_report_matches_the_summary",
    "test_machine_compare_writes_its_table_from_the_runs_numbers",
    "test_an_interrupted_study_resumes_without_repeating_or_losing_samples",
    "test_compare_runs_the_feedforward_on_every_test_and_the_coupling_on_the_circle",
    "test_the_smooth_drive_makes_every_move_monotone_within_its_band",
    "test_fit_md_validation_is_a_rerun_of_the_fitted_machine",
    "test_a_lost_scheduler_is_one_line_and_resume_runs_what_it_did_not_finish",
    "test_robustness_reports_the_worst_of_its_studys_own_results",
)


def pytest_collection_modifyitems(session, config, items):
    """The longest tests first (the rest in their own order): two workers then finish
    together instead of one waiting on a long test that started last. Only the order
    changes; a name missing here only runs in its usual place."""
    rank = {name: i for i, name in enumerate(HEAVY_FIRST)}
    items.sort(key=lambda item: rank.get(item.originalname, len(rank)))
