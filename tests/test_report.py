"""The campaign report on built tables of trials: which trials count, what a claim says when it cannot be tested,
the status counts, and the flight envelope of closed-loop trials."""

import re

import numpy as np
import pandas as pd
import pytest

from quadsim.experiment.statistics import wilson_interval
from quadsim.report import (accuracy_rows, claim_lines, envelope_stops, envelope_table, normalised, paired_ratio,
                            status_counts, status_text, timing_rows, write_report)

SCENARIOS = {"calm": 0.0, "storm": 20.0}
#: Position RMSE and median step time of each filter relative to the EKF.
RMSE_FACTOR = {"ekf": 1.0, "ukf": 0.8, "pf": 1.5}
STEP_US = {"ekf": 20.0, "ukf": 60.0, "pf": 900.0}


def trials(filters=("ekf", "ukf"), seeds=range(6), *, seed=0) -> pd.DataFrame:
    """A table shaped like ``TrialStore.table``: every trial complete with filter status ok, the UKF 20% more
    accurate than the EKF at every seed (with noise), step times in a fixed order."""
    rng = np.random.default_rng(seed)
    rows = []
    for s in seeds:
        for scenario, w20 in SCENARIOS.items():
            base = 0.05 * (1 + w20 / 10) * rng.lognormal(0, 0.3)
            for name in filters:
                rows.append({
                    "trial_id": f"{scenario}_{name}_seed{s}", "scenario": scenario, "config_path": f"{scenario}.yaml",
                    "filter": name, "params_path": "default", "seed": s, "duration_s": 10.0, "w20_mps": w20,
                    "sigma_u_mps": w20 / 10, "sigma_w_mps": w20 / 20, "wind_model": "von_karman",
                    "n_particles": 500 if name == "pf" else None,
                    "rmse_position": base * RMSE_FACTOR[name] * rng.lognormal(0, 0.02),
                    "nees_mean": 6.0 * rng.lognormal(0, 0.1), "nees_lo_95": 5.5, "nees_hi_95": 6.5,
                    "measurement_rmse_p_n": 0.1, "measurement_rmse_h": 0.1,
                    "step_time_us_median": STEP_US[name] * rng.lognormal(0, 0.05), "wall_time_s": 1.0,
                    "truth_digest": f"{scenario}{s}", "code_digest": "abc", "status": "complete",
                    "crash_time_s": None, "filter_status": "ok", "status_detail": None, "error": None})
    return pd.DataFrame(rows)


def claim(text: str, letter: str) -> str:
    """The first line of claim (letter) in the report."""
    return next(line for line in text.splitlines() if line.startswith(f"- **({letter})"))


def test_claims_about_a_filter_that_was_not_requested_say_so(tmp_path):
    text = write_report(trials(), tmp_path, filters=["ekf", "ukf"]).read_text()
    assert "HOLDS" in claim(text, "a")  # the UKF is 20% more accurate at every seed
    for letter in "bcd":
        assert claim(text, letter).endswith("not tested: pf was not in this campaign.")
    assert "left out" not in text.lower() and "see Trials" not in text  # nothing is left out: no such pointer
    assert (tmp_path / "rmse_position.png").is_file()


def test_a_requested_filter_without_finished_trials_is_not_blamed_on_failures(tmp_path):
    text = write_report(trials(), tmp_path, filters=["ekf", "ukf", "pf"]).read_text()
    assert "no pf trial of this campaign has finished" in claim(text, "d")
    assert "Trials left out" not in text


def test_a_claim_whose_trials_were_left_out_points_to_a_list_that_exists(tmp_path):
    frame = trials(("ekf", "ukf", "pf"))
    pf = frame["filter"] == "pf"
    frame.loc[pf, "status"] = "error"
    frame.loc[pf, "error"] = "LinAlgError: Singular matrix"
    frame.loc[pf, ["rmse_position", "step_time_us_median", "nees_mean"]] = np.nan
    frame.loc[pf, "filter_status"] = None
    text = write_report(frame, tmp_path, filters=["ekf", "ukf", "pf"]).read_text()
    for letter in "bcd":
        assert "none of the 12 pf trials" in claim(text, letter) and "see Trials left out above" in claim(text, letter)
    assert "\n## Trials left out\n" in text
    section = text.split("\n## Trials left out\n")[1].split("\n## ")[0]
    assert "- pf at calm: 6 of 6 trials, error: LinAlgError: Singular matrix (seeds 0, 1, 2, 3, 4, 5)" in section
    assert "- pf at storm: 6 of 6 trials, error: LinAlgError: Singular matrix" in section
    assert "HOLDS" in claim(text, "a")


def broken_trials() -> pd.DataFrame:
    """Trials of every status; the ones that do not count have an RMSE that would contradict claim (a)."""
    frame = trials(seeds=range(8))
    ukf_storm = (frame["filter"] == "ukf") & (frame.scenario == "storm")
    cases = {
        0: {"status": "crashed", "crash_time_s": 3.25},
        1: {"filter_status": "lost", "status_detail": "position error above 37 sigma for 2.0 s"},
        2: {"filter_status": "collapsed", "status_detail": "covariance not positive definite"},
        3: {"status": "unstable"},
        4: {"status": "nonfinite"},
        5: {"status": "error", "error": "ValueError: boom", "filter_status": None},
    }
    for seed, values in cases.items():
        at = ukf_storm & (frame.seed == seed)
        for column, value in values.items():
            frame.loc[at, column] = value
        frame.loc[at, "rmse_position"] = 50.0  # far worse than the EKF: counted, it would flip claim (a)
    return frame


def test_statuses_are_counted_per_scenario_and_filter():
    counts = status_counts(broken_trials()).set_index(["scenario", "filter"])
    storm = counts.loc[("storm", "ukf")]
    assert storm["trials"] == 8
    assert (storm["complete"], storm["crashed"], storm["unstable"], storm["nonfinite"], storm["error"]) == (4, 1, 1,
                                                                                                           1, 1)
    assert (storm["filter ok"], storm["filter lost"], storm["filter collapsed"]) == (5, 1, 1)
    assert storm["used for accuracy"] == 2  # seeds 6 and 7
    for key in [("calm", "ekf"), ("calm", "ukf"), ("storm", "ekf")]:
        row = counts.loc[key]
        assert row["trials"] == row["complete"] == row["filter ok"] == row["used for accuracy"] == 8
        assert row["crashed"] == row["error"] == row["filter lost"] == 0
    assert list(counts.index) == [("calm", "ekf"), ("calm", "ukf"), ("storm", "ekf"), ("storm", "ukf")]
    text = status_text(broken_trials())
    assert re.search(r"storm\s+ukf\s+8\s+4\s+1\s+1\s+1\s+1\s+5\s+1\s+1\s+2", text), text


def test_the_report_lists_every_left_out_trial_with_its_reason_and_uses_only_ok_trials(tmp_path):
    frame = broken_trials()
    text = write_report(frame, tmp_path, filters=["ekf", "ukf"]).read_text()
    assert "| storm | ukf | 8 | 4 | 1 | 1 | 1 | 1 | 5 | 1 | 1 | 2 |" in text
    section = text.split("\n## Trials left out\n")[1].split("\n## ")[0]
    assert "6 of 32 trials are left out" in section
    expected = ["crashed at 3.25 s (seed 0)",
                "filter lost (position error above 37 sigma for 2.0 s) (seed 1)",
                "filter collapsed (covariance not positive definite) (seed 2)",
                "unstable (seed 3)", "nonfinite (seed 4)", "error: ValueError: boom (seed 5)"]
    for reason in expected:
        assert f"- ukf at storm: 1 of 8 trials, {reason}" in section
    assert section.count("\n- ") == 6
    # Claim (a) holds: pooled over 8 calm pairs and the 2 storm pairs at which both filters count.
    line = claim(text, "a")
    assert "HOLDS" in line
    pooled = re.search(r"position RMSE ukf / ekf = (\S+) \[\S+, (\S+)\] \(n = 10\)", text)
    assert pooled and 0.75 < float(pooled[1]) < 0.85 and float(pooled[2]) < 1, text
    assert re.search(r"  - storm: [a-z ]+; ukf/ekf \S+ \[\S+, \S+\] \(n = 2\)", text)
    # Step times count every trial that ran (all but the error): 15 pairs for EKF/UKF.
    assert paired_ratio(timing_rows(normalised(frame)), "step_time_us_median", "ekf", "ukf").n == 15


def test_accuracy_rows_drop_a_non_finite_rmse_even_when_the_status_is_ok():
    frame = trials()
    frame.loc[0, "rmse_position"] = np.inf
    assert len(accuracy_rows(normalised(frame))) == len(frame) - 1


def test_tables_written_before_the_status_columns_still_report(tmp_path):
    frame = trials().drop(columns=["filter_status", "status_detail", "crash_time_s"])
    frame.loc[frame.seed == 0, "status"] = "non-finite state"  # the old name of nonfinite
    counts = status_counts(frame).set_index(["scenario", "filter"])
    assert counts.loc[("calm", "ekf"), "nonfinite"] == 1 and counts.loc[("calm", "ekf"), "filter ok"] == 6
    text = write_report(frame, tmp_path).read_text()
    assert "- ekf at calm: 1 of 6 trials, nonfinite (seed 0)" in text


def test_no_trial_that_counts_still_gives_the_statuses(tmp_path):
    frame = trials()
    frame["filter_status"] = "lost"
    text = write_report(frame, tmp_path, filters=["ekf", "ukf"]).read_text()
    assert "No trial completed with filter status ok" in text
    assert "| calm | ekf | 6 | 6 | 0 | 0 | 0 | 0 | 0 | 6 | 0 | 0 |" in text
    assert "none of the 12 ekf trials completed with filter status ok; see Trials left out above" in claim(text, "a")
    assert claim(text, "b").endswith("not tested: pf was not in this campaign.")


@pytest.mark.parametrize("filters", [None, ["ekf", "ukf"]])
def test_claim_lines_default_to_the_filters_in_the_table(filters):
    lines = claim_lines(normalised(trials()), ["calm", "storm"], filters)
    assert any("pf was not in this campaign" in line for line in lines)


def test_an_empty_table_gives_a_short_report(tmp_path):
    assert "No trial has finished yet" in write_report(trials().iloc[:0], tmp_path).read_text()


# --- the flight envelope ---------------------------------------------------------------------------------------

#: Closed-loop wind levels: alphabetical order (cat1, cat5, mil_light) is not the order of W20.
LEVELS = {"hold_cat1": 33.0, "hold_cat5": 70.0, "hold_mil_light": 7.7}
#: Seeds whose vehicle crashes, and when, per (level, filter); the others fly the whole 60 s.
CRASHES = {("hold_cat1", "ekf"): ({0, 1}, 30.0), ("hold_cat1", "ukf"): ({0, 1, 2, 3, 4, 5}, 10.0),
           ("hold_cat5", "oracle"): ({0, 1, 2, 3}, 45.0), ("hold_cat5", "ekf"): ({0, 1, 2, 3, 4, 5, 6}, 40.0),
           ("hold_cat5", "ukf"): ({0, 1, 2, 3, 4, 5, 6, 7}, 10.0)}
#: Tracking RMSE of each filter's vehicle relative to the oracle's at the same seed.
TRACKING_FACTOR = {"oracle": 1.0, "ekf": 1.3, "ukf": 1.5}


def closed_loop_trials(seeds=range(10)) -> pd.DataFrame:
    """Closed-loop trials of the oracle, EKF and UKF shaped like the campaign's rows. A crashed flight's tracking
    RMSE is 99 m: counted, it would swamp every mean and ratio."""
    rng = np.random.default_rng(5)
    frame = trials(("ekf", "ukf"), seeds).iloc[:0]
    rows = []
    for s in seeds:
        for scenario, w20 in LEVELS.items():
            oracle = 0.01 * (1 + w20 / 10) * rng.lognormal(0, 0.3)
            for name in ("oracle", "ekf", "ukf"):
                crashed_seeds, at = CRASHES.get((scenario, name), (set(), None))
                crashed = s in crashed_seeds
                rows.append({
                    "trial_id": f"{scenario}_{name}_seed{s}", "scenario": scenario, "config_path": f"{scenario}.yaml",
                    "filter": name, "params_path": "default", "seed": s, "duration_s": 60.0, "w20_mps": w20,
                    "sigma_u_mps": w20 / 5, "sigma_w_mps": w20 / 10, "wind_model": "von_karman",
                    "n_particles": None, "rmse_position": 0.0 if name == "oracle" else 0.02 * rng.lognormal(0, 0.1),
                    "nees_mean": 6.0, "nees_lo_95": 5.5, "nees_hi_95": 6.5, "measurement_rmse_p_n": 0.1,
                    "measurement_rmse_h": 0.1, "step_time_us_median": 30.0, "wall_time_s": 1.0,
                    "truth_digest": f"{scenario}{s}", "code_digest": "abc",
                    "status": "crashed" if crashed else "complete", "crash_time_s": at if crashed else None,
                    "filter_status": "ok", "status_detail": None, "error": None, "closed_loop": True,
                    "tracking_rmse_position": 99.0 if crashed else
                    oracle * TRACKING_FACTOR[name] * rng.lognormal(0, 0.02),
                    "flight_time_s": at if crashed else 60.0})
    return pd.concat([frame, pd.DataFrame(rows)], ignore_index=True)


def test_envelope_survival_is_counted_per_level_by_wind_with_wilson_intervals():
    table = envelope_table(closed_loop_trials())
    assert list(dict.fromkeys(table.scenario)) == ["hold_mil_light", "hold_cat1", "hold_cat5"]  # by W20
    assert list(table["filter"][:3]) == ["oracle", "ekf", "ukf"]  # the ceiling first
    for row in table.itertuples():
        crashed = len(CRASHES.get((row.scenario, row.filter), ((), None))[0])
        assert (row.flown, row.survived, row.crashes) == (10, 10 - crashed, crashed)
        assert (row.survival_lo, row.survival_hi) == wilson_interval(10 - crashed, 10)
    # 2 of 10: Wilson 95% interval 5.7% to 51.0% (Wilson 1927, z = 1.96)
    cat5_ukf = table[(table.scenario == "hold_cat5") & (table["filter"] == "ukf")].iloc[0]
    assert cat5_ukf.survival_lo == pytest.approx(0.0567, abs=5e-4) and cat5_ukf.survival_hi == pytest.approx(
        0.5098, abs=5e-4)
    # time aloft: 2 survivors at 60 s, 8 crashes at 10 s
    assert cat5_ukf.time_aloft_s == pytest.approx((2 * 60 + 8 * 10) / 10)
    assert (cat5_ukf.crash_median_s, cat5_ukf.crash_first_s) == (10.0, 10.0)
    stops = envelope_stops(table)
    assert stops["oracle"] is None  # 6 of 10 survive at Category 5: not below half
    assert stops["ekf"]["scenario"] == "hold_cat5"  # 8 of 10 at cat1, 3 of 10 at cat5
    assert stops["ukf"]["scenario"] == "hold_cat1"  # 4 of 10 at cat1


def test_envelope_tracking_counts_only_the_survivors_and_pairs_each_filter_with_the_oracle():
    frame = closed_loop_trials()
    table = envelope_table(frame).set_index(["scenario", "filter"])
    for (scenario, name), row in table.iterrows():
        block = frame[(frame.scenario == scenario) & (frame["filter"] == name)]
        kept = block[block.status == "complete"].tracking_rmse_position
        assert row.tracking_mean == pytest.approx(kept.mean(), rel=1e-12)  # no crashed 99 m among them
        assert kept.min() <= row.tracking_lo < row.tracking_hi <= kept.max()
        if name == "oracle":
            assert row.vs_oracle is None
            continue
        # by hand: the geometric mean of the per-seed ratios at the seeds where both vehicles survived
        both = pd.merge(block[block.status == "complete"], frame[(frame.scenario == scenario)
                        & (frame["filter"] == "oracle") & (frame.status == "complete")], on="seed")
        ratios = both.tracking_rmse_position_x / both.tracking_rmse_position_y
        assert row.vs_oracle.n == len(both)
        assert row.vs_oracle.value == pytest.approx(np.exp(np.log(ratios).mean()), rel=1e-12)
        # 2% lognormal noise on the factor: a 95% t-interval from >= 2 pairs brackets it and excludes 1
        assert row.vs_oracle.lo < TRACKING_FACTOR[name] < row.vs_oracle.hi and row.vs_oracle.lo > 1


def test_the_report_gives_the_envelope_where_it_stops_and_who_stays_aloft_longest(tmp_path):
    text = write_report(closed_loop_trials(), tmp_path, filters=["oracle", "ekf", "ukf"]).read_text()
    section = text.split("\n## The flight envelope\n")[1].split("\n## ")[0]
    rows = [line for line in section.splitlines() if line.startswith("| hold_")]
    assert [r.split(" | ")[0][2:] for r in rows[::3]] == ["hold_mil_light", "hold_cat1", "hold_cat5"]
    assert "| hold_cat5 | 70 | ukf | 2 / 10 | 20% [6%, 51%] | 20 [" in section
    assert "Wilson" in section and "over the trials that survived only" in section
    assert "- oracle: it does not stop within the levels flown" in section
    assert "- ekf: at hold_cat5 (W20 70 m/s): 3 of 10 survived" in section
    assert "- ukf: at hold_cat1 (W20 33 m/s): 4 of 10 survived" in section and "it flew hold_mil_light and below" in section
    # EKF crashes later and less often than the UKF, at every level where either crashes
    longest = next(line for line in section.splitlines() if line.startswith("**Longest aloft**"))
    assert "(hold_cat1, hold_cat5)" in longest and longest.index("ekf") < longest.index("ukf")
    assert re.search(r"time aloft ekf / ukf, paired per seed .*: ekf keeping its vehicle aloft longer holds", section)
    assert (tmp_path / "envelope.png").stat().st_size > 10_000 and "![flight envelope](envelope.png)" in section
    # the oracle flies, but has no estimate to score
    table = text.split("\n## Per scenario and filter\n")[1].split("\n## ")[0]
    assert "| ekf |" in table and "| oracle |" not in table
    # crashes at one level are one line, each seed with its time
    assert "- ukf at hold_cat1: 6 of 10 trials, crashed (seeds 0 at 10 s, 1 at 10 s, 2 at 10 s" in text


def test_an_open_loop_campaign_has_no_envelope(tmp_path):
    text = write_report(trials(), tmp_path).read_text()
    assert "flight envelope" not in text.lower() and not (tmp_path / "envelope.png").exists()
    assert len(envelope_table(trials())) == 0


# --- the command ---------------------------------------------------------------------------------------------

from tests.conftest import run_command  # noqa: E402


def one_line_error(result, *words):
    assert result.returncode == 2, (result.returncode, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert lines[0].startswith("python -m quadsim.report: error: ") and all(w in lines[0] for w in words), lines[0]


@pytest.mark.parametrize("how", [["--out", "{d}"], ["{d}"], ["{d}", "--out", "{d}"], []])
def test_report_takes_the_campaigns_out_folder_as_the_campaign_names_it(tmp_path, how):
    folder = tmp_path / "runs" / "campaign"  # the campaign's default --out, from the working directory
    folder.mkdir(parents=True)
    trials().to_parquet(folder / "trials.parquet")
    result = run_command("quadsim.report", *[a.format(d=folder) for a in how])
    assert result.returncode == 0, result.stderr
    assert (folder / "report.md").read_text().startswith("# Monte Carlo campaign")


def test_report_refuses_two_different_folders(tmp_path):
    one_line_error(run_command("quadsim.report", tmp_path / "a", "--out", tmp_path / "b"), "--out", "give one")


@pytest.mark.parametrize("make, words", [
    (lambda d: (pd.DataFrame({"a": [1, 2]}).to_parquet(d / "trials.parquet"), d)[1],
     ["trials.parquet", "not a campaign table", "no column trial_id"]),
    (lambda d: (pd.DataFrame({"trial_id": ["x"], "seed": [0]}).to_parquet(d / "t.parquet"), d / "t.parquet")[1],
     ["t.parquet", "not a directory"]),
    (lambda d: ((d / "trials.parquet").write_bytes(b"PAR1 not really"), d)[1], ["trials.parquet", "cannot be read"]),
    (lambda d: d / "empty", ["trials.parquet", "no such file"]),
])
def test_report_on_what_is_not_a_campaign_table_is_one_line(tmp_path, make, words):
    one_line_error(run_command("quadsim.report", "--out", make(tmp_path)), *words)
    assert not (tmp_path / "report.md").exists()


def test_filter_names_are_shown_as_typed(tmp_path):
    frame = trials()
    frame.loc[frame["filter"] == "ukf", "filter"] = "my_filters:Kalman"
    text = status_text(frame)
    assert "ekf" in text and "my_filters:Kalman" in text and "EKF" not in text and "MY_FILTERS" not in text
    report = write_report(frame, tmp_path).read_text()
    assert "| calm | ekf |" in report and "| calm | my_filters:Kalman |" in report
    assert "| EKF |" not in report and "MY_FILTERS" not in report


def test_report_help_names_every_default_and_explains_every_option():
    from quadsim.report import build_parser

    assert "runs/campaign" in run_command("quadsim.report", "--help").stdout
    for action in build_parser()._actions:
        if action.dest != "help":
            assert action.help and "default" in action.help, action.dest
